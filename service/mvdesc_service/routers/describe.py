"""``POST /v1/describe`` (and ``POST /describe``): a cloud upload + keypoints -> descriptors."""

from __future__ import annotations

from fastapi import APIRouter, Depends, File, Form, Request, Response, UploadFile

from mvdesc.checkpoint import LoadedModel
from mvdesc.inference import CachedCloud, DescribeOptions, DescribeStats
from mvdesc.pipeline import describe_cloud

from ..cloud_cache import PreparedUpload, upload_key
from ..deps import ServiceState, get_model, get_state
from ..errors import ApiError
from ..forms import check_num_keypoints, describe_options
from ..schemas import DescribeResponse, error_responses
from ..uploads import UPLOAD_FORMATS, parse_keypoints, read_cloud_upload
from .common import NPY, UPLOAD_ERRORS, Timer, body_rules, cloud_warnings, ms, npy_response, read_upload, run_job, wants_npy
from .model_info import model_ref

router = APIRouter(tags=["descriptors"])

DOC = dict(
    response_model=DescribeResponse,
    summary="Descriptors for keypoints of one cloud",
    description=(
        f"Multipart upload: `cloud` ({UPLOAD_FORMATS}, metres) and either `keypoints` (JSON array of "
        "distinct 0-based point indices) or `num_keypoints` (the server samples them with `seed`: "
        "`numpy.random.default_rng(seed).choice(N, K, replace=False)`, sorted, and returns them; a count "
        "above the cloud's size is capped with a warning). "
        "With `Accept: application/x-npy` the body is a float32 K x dim .npy array instead of JSON. "
        "The server keeps prepared clouds by content (`MVDESC_CLOUD_CACHE_MB`): describing more keypoints of a "
        "cloud sent before skips its reading and preparation (header `X-MVDesc-Cloud-Cache`: hit, miss or off); "
        "the descriptors are the same either way."
    ),
    responses={200: {"content": {NPY: {}}, "description": "descriptors (JSON, or .npy with Accept: application/x-npy)"},
               **error_responses(*UPLOAD_ERRORS)},
    openapi_extra=body_rules({"oneOf": [{"required": ["keypoints"]}, {"required": ["num_keypoints"]}]}),
)


@router.post("/v1/describe", operation_id="describe", **DOC)
@router.post("/describe", operation_id="describe_unversioned", **{**DOC, "summary": DOC["summary"] + " (same as /v1/describe)"})
async def describe_endpoint(
    request: Request,
    response: Response,
    cloud: UploadFile = File(..., description=f"point cloud ({UPLOAD_FORMATS}; metres)"),
    keypoints: str | None = Form(None, description="JSON array of point indices, e.g. [0, 17, 256]"),
    num_keypoints: int | None = Form(None, ge=1, description="sample this many keypoints instead"),
    seed: int = Form(0, ge=0, lt=2**31, description="sampling seed for num_keypoints"),
    options: DescribeOptions = Depends(describe_options),
    state: ServiceState = Depends(get_state),
    lm: LoadedModel = Depends(get_model),
):
    s = state.settings
    if (keypoints is None) == (num_keypoints is None):
        raise ApiError("bad_parameter", "give exactly one of keypoints or num_keypoints")
    check_num_keypoints(num_keypoints, s)
    data = await read_upload(cloud)

    def read() -> PreparedUpload:
        pc = read_cloud_upload(data, cloud.filename, "cloud", s.max_points)
        return PreparedUpload(CachedCloud(pc), tuple(cloud_warnings(pc.points, "cloud")))

    def work(deadline):
        timer = Timer()
        key = upload_key(data, "cloud", cloud.filename, s.max_points) if state.clouds.enabled else ""
        upload, hit = state.clouds.get(key, read)
        # "parse": reading and checking the upload (a cache hit: its digest and lookup)
        timer.mark("parse")
        kp = parse_keypoints("keypoints", keypoints, len(upload.cloud), s.max_keypoints)
        stats = DescribeStats()
        desc, prep = describe_cloud(upload.cloud, lm, options, keypoints=kp, num_keypoints=num_keypoints, seed=seed,
                                    progress=False, stats=stats, deadline=deadline)
        state.clouds.settle(key)
        # "normals": describe's preparation (validation, sampling unless kept, normals at the keypoints, radii)
        timing = timer.result(normals=ms(stats.prepare_s), index=ms(stats.index_s), render=ms(stats.render_s),
                              network=ms(stats.network_s))
        cache = "off" if not state.clouds.enabled else "hit" if hit else "miss"
        return desc, prep.keypoints, prep.warnings + list(upload.warnings), timing, cache

    desc, kp, warnings, timing, cache = await run_job(state, work)
    state.metrics.keypoints.inc(len(kp))
    sampled = keypoints is None
    if wants_npy(request):
        headers = {"X-MVDesc-Model": lm.model_id, "X-MVDesc-Count": str(len(kp)), "X-MVDesc-Dim": str(desc.shape[1]),
                   "X-MVDesc-Timing-Ms": str(timing["total"]), "X-MVDesc-Cloud-Cache": cache}
        if sampled:
            headers["X-MVDesc-Sample-Seed"] = str(seed)
        return npy_response(desc, headers)
    response.headers["X-MVDesc-Cloud-Cache"] = cache
    return DescribeResponse(
        descriptors=desc.tolist(), keypoints=kp.tolist(), dim=int(desc.shape[1]), model=model_ref(lm),
        seed=seed if sampled else None, warnings=warnings, timing_ms=timing,
    )
