"""``POST /v1/describe`` (and ``POST /describe``): a cloud upload + keypoints -> descriptors."""

from __future__ import annotations

from fastapi import APIRouter, Depends, File, Form, Request, UploadFile

from mvdesc.checkpoint import LoadedModel
from mvdesc.inference import DescribeOptions, DescribeStats
from mvdesc.pipeline import describe_cloud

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
        "With `Accept: application/x-npy` the body is a float32 K x dim .npy array instead of JSON."
    ),
    responses={200: {"content": {NPY: {}}, "description": "descriptors (JSON, or .npy with Accept: application/x-npy)"},
               **error_responses(*UPLOAD_ERRORS)},
    openapi_extra=body_rules({"oneOf": [{"required": ["keypoints"]}, {"required": ["num_keypoints"]}]}),
)


@router.post("/v1/describe", operation_id="describe", **DOC)
@router.post("/describe", operation_id="describe_unversioned", **{**DOC, "summary": DOC["summary"] + " (same as /v1/describe)"})
async def describe_endpoint(
    request: Request,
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

    def work(deadline):
        timer = Timer()
        pc = read_cloud_upload(data, cloud.filename, "cloud", s.max_points)
        timer.mark("parse")
        kp = parse_keypoints("keypoints", keypoints, len(pc), s.max_keypoints)
        stats = DescribeStats()
        desc, prep = describe_cloud(pc, lm, options, keypoints=kp, num_keypoints=num_keypoints, seed=seed,
                                    progress=False, stats=stats, deadline=deadline)
        # "normals": describe's preparation (validation, sampling, normals at the keypoints, radii)
        timing = timer.result(normals=ms(stats.prepare_s), index=ms(stats.index_s), render=ms(stats.render_s),
                              network=ms(stats.network_s))
        return desc, prep.keypoints, prep.warnings + cloud_warnings(prep.cloud.points, "cloud"), timing

    desc, kp, warnings, timing = await run_job(state, work)
    state.metrics.keypoints.inc(len(kp))
    sampled = keypoints is None
    if wants_npy(request):
        headers = {"X-MVDesc-Model": lm.model_id, "X-MVDesc-Count": str(len(kp)), "X-MVDesc-Dim": str(desc.shape[1]),
                   "X-MVDesc-Timing-Ms": str(timing["total"])}
        if sampled:
            headers["X-MVDesc-Sample-Seed"] = str(seed)
        return npy_response(desc, headers)
    return DescribeResponse(
        descriptors=desc.tolist(), keypoints=kp.tolist(), dim=int(desc.shape[1]), model=model_ref(lm),
        seed=seed if sampled else None, warnings=warnings, timing_ms=timing,
    )
