"""``POST /v1/register`` (and ``POST /register``): two cloud uploads -> correspondences + rigid transform
(source -> target)."""

from __future__ import annotations

from dataclasses import asdict

from fastapi import APIRouter, Depends, File, Form, UploadFile

from mvdesc.checkpoint import LoadedModel
from mvdesc.inference import DescribeOptions, DescribeStats
from mvdesc.pipeline import register_clouds
from mvdesc.registration import RansacOptions, SuccessRule

from ..deps import ServiceState, get_model, get_state
from ..errors import ApiError
from ..schemas import RegisterResponse
from ..uploads import UPLOAD_FORMATS, parse_keypoints, parse_origin, parse_radius, read_cloud_upload
from .common import Timer, cloud_warnings, ms, read_upload, run_job
from .model_info import model_ref

router = APIRouter(tags=["registration"])

DOC = dict(
    response_model=RegisterResponse,
    summary="Register source onto target",
    description=(
        f"Multipart upload: `source` and `target` ({UPLOAD_FORMATS}; metres), optional `source_keypoints` / "
        "`target_keypoints` (JSON arrays of distinct point indices) or `num_keypoints` (sampled per cloud without "
        "indices; default 1000, or all points if fewer), RANSAC options and `icp`. The transform maps source into "
        "target's frame: for a 3DMatch pair (i, j), send fragment j as source and i as target. Same request and "
        "seed, same answer. A registration that found nothing still answers 200, with `success: false` and a "
        "`reason` (too_few_correspondences, ransac_no_consensus, insufficient_evidence: support within what random "
        "matches give, too little overlap, or one cloud put where the other's sensor saw empty space); "
        "`confidence` and `evidence` say how well it is supported. RANSAC's "
        "transform is refined by ICP on the clouds' canonical samples unless `icp` is false, and ICP is kept only "
        "when it does not lower the fit (`stages` reports RANSAC and ICP, `transform_source` which one was returned)."
    ),
)


@router.post("/v1/register", operation_id="register", **DOC)
@router.post("/register", operation_id="register_unversioned", **{**DOC, "summary": DOC["summary"] + " (same as /v1/register)"})
async def register_endpoint(
    source: UploadFile = File(..., description="cloud moved into the target's frame"),
    target: UploadFile = File(..., description="target cloud"),
    source_keypoints: str | None = Form(None, description="JSON array of source point indices"),
    target_keypoints: str | None = Form(None, description="JSON array of target point indices"),
    num_keypoints: int | None = Form(None, ge=1, description="keypoints sampled per cloud without given indices"),
    distance: float = Form(0.05, gt=0, le=10.0, description="RANSAC inlier distance, metres"),
    max_iterations: int = Form(50_000, ge=1, le=10_000_000),
    confidence: float = Form(0.999, gt=0, le=1),
    seed: int = Form(0, ge=0, lt=2**31, description="RANSAC seed (also seeds keypoint sampling)"),
    icp: bool = Form(True, description="refine RANSAC's transform with point-to-plane ICP on the clouds' canonical samples "
                                       "(kept only when it does not lower the fit); false: RANSAC's transform, counted as found "
                                       "only if ICP would move it by at most 15 degrees / 30 cm"),
    radius: str | None = Form(None),
    dist_factor: float | None = Form(None, gt=0),
    sensor_origin: str | None = Form(None, description="JSON [x, y, z]: where each cloud's sensor was, in that cloud's "
                                                       "frame (normals face it; the free-space check looks from it)"),
    free_space_check: bool = Form(True, description="count a pose as found only if it puts at most 8 % of either cloud "
                                                    "in space the other's sensor saw empty; false for clouds not in "
                                                    "their sensor's frame (e.g. already in a world frame)"),
    frame: str | None = Form(None, description="keypoint frame (default: the one the model was trained in): 'up' (the checkpoint's up vector: upright scans) "
                                        "or 'local' (each keypoint's own tangent axis: the same descriptor however the "
                                        "cloud is turned)"),
    state: ServiceState = Depends(get_state),
    lm: LoadedModel = Depends(get_model),
):
    s = state.settings
    if num_keypoints is not None and num_keypoints > s.max_keypoints:
        raise ApiError("too_many_keypoints", f"num_keypoints={num_keypoints}; this server accepts at most {s.max_keypoints}")
    default_count = min(s.default_register_keypoints, s.max_keypoints)
    opts = RansacOptions(distance=distance, max_iterations=max_iterations, confidence=confidence, seed=seed)
    r = parse_radius(radius)
    origin = parse_origin(sensor_origin)
    # checked here, before the upload is read (InputError bad_parameter: 422)
    options = DescribeOptions(radius=r, dist_factor=dist_factor, sensor_origin=origin, device=s.device,
                              precision=s.precision, engine=s.engine, frame=frame)
    src_bytes = await read_upload(source)
    tgt_bytes = await read_upload(target)

    def work(deadline):
        timer = Timer()
        src = read_cloud_upload(src_bytes, source.filename, "source", s.max_points)
        tgt = read_cloud_upload(tgt_bytes, target.filename, "target", s.max_points)
        timer.mark("parse")
        skp = parse_keypoints("source_keypoints", source_keypoints, len(src), s.max_keypoints)
        tkp = parse_keypoints("target_keypoints", target_keypoints, len(tgt), s.max_keypoints)
        stats = DescribeStats()
        result, ps, pt = register_clouds(
            src, tgt, lm, options, source_keypoints=skp, target_keypoints=tkp, num_keypoints=num_keypoints, ransac=opts,
            icp=icp, rule=SuccessRule() if free_space_check else SuccessRule(max_free_space=None),
            progress=False, stats=stats, deadline=deadline,
            default_keypoints=default_count,
        )
        warnings = ps.warnings + pt.warnings
        warnings += cloud_warnings(ps.cloud.points, "source") + cloud_warnings(pt.cloud.points, "target")
        timing = timer.result(render=ms(stats.render_s), network=ms(stats.network_s))
        return result, ps.keypoints, pt.keypoints, warnings, timing

    result, skp, tkp, warnings, timing = await run_job(state, work)
    state.metrics.keypoints.inc(len(skp) + len(tkp))
    corr = result.correspondences
    pairs = [[int(skp[a]), int(tkp[b])] for a, b in corr]
    return RegisterResponse(
        success=result.success, reason=result.reason, message=result.message, transform_source=result.transform_source,
        confidence=result.confidence, evidence=result.evidence,
        stages=result.stages(),
        transformation=result.transformation.tolist(), fitness=result.fitness, inlier_rmse=result.inlier_rmse,
        correspondences=pairs, inliers=result.inliers.tolist(), num_correspondences=result.num_correspondences,
        num_inliers=result.num_inliers, seed=result.seed, source_keypoints=skp.tolist(), target_keypoints=tkp.tolist(),
        ransac=asdict(opts), icp=result.icp, model=model_ref(lm), warnings=warnings, timing_ms=timing,
    )
