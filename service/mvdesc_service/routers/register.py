"""``POST /v1/register`` (and ``POST /register``): two cloud uploads -> correspondences + rigid transform
(source -> target)."""

from __future__ import annotations

from dataclasses import asdict

from fastapi import APIRouter, Depends, File, Form, UploadFile

from mvdesc.checkpoint import LoadedModel
from mvdesc.inference import DescribeOptions, DescribeStats
from mvdesc.pipeline import register_clouds
from mvdesc.registration import CANDIDATE_KINDS, ESTIMATOR_NAMES, RansacOptions, SuccessRule
from mvdesc.registration.options import MAX_VERIFY

from ..deps import ServiceState, get_model, get_state
from ..forms import check_num_keypoints, describe_options
from ..schemas import RegisterResponse, error_responses
from ..uploads import UPLOAD_FORMATS, parse_keypoints, read_cloud_upload
from .common import UPLOAD_ERRORS, Timer, cloud_warnings, ms, read_upload, run_job
from .model_info import model_ref

router = APIRouter(tags=["registration"])

DOC = dict(
    response_model=RegisterResponse,
    summary="Register source onto target",
    description=(
        f"Multipart upload: `source` and `target` ({UPLOAD_FORMATS}; metres), optional `source_keypoints` / "
        "`target_keypoints` (JSON arrays of distinct point indices) or `num_keypoints` (sampled per cloud without "
        "indices; default 1000, or all points if fewer), the `estimator` (`sc2`, default, or `ransac` with its "
        "options) and its `candidates`, and `icp`. The transform maps source into "
        "target's frame: for a 3DMatch pair (i, j), send fragment j as source and i as target. Same request and "
        "seed, same answer. A registration that found nothing still answers 200, with `success: false` and a "
        "`reason` (too_few_correspondences, degenerate_correspondences, ransac_no_consensus, insufficient_evidence: "
        "support within what random "
        "matches give, too little overlap, or one cloud put where the other's sensor saw empty space); "
        "`confidence` and `evidence` say how well it is supported. The estimator's "
        "transform is refined by ICP on the clouds' canonical samples unless `icp` is false, and ICP is kept only "
        "when it does not lower the fit (`stages` reports the estimator and ICP, `transform_source` which one was "
        "returned, `timing_ms` each stage)."
    ),
    responses=error_responses(*UPLOAD_ERRORS),
)


@router.post("/v1/register", operation_id="register", **DOC)
@router.post("/register", operation_id="register_unversioned", **{**DOC, "summary": DOC["summary"] + " (same as /v1/register)"})
async def register_endpoint(
    source: UploadFile = File(..., description="cloud moved into the target's frame"),
    target: UploadFile = File(..., description="target cloud"),
    source_keypoints: str | None = Form(None, description="JSON array of source point indices"),
    target_keypoints: str | None = Form(None, description="JSON array of target point indices"),
    num_keypoints: int | None = Form(None, ge=1, description="keypoints sampled per cloud without given indices"),
    # the names are checked by RansacOptions (bad_parameter), the schema only states them
    estimator: str = Form(RansacOptions.estimator, description="pose estimator: sc2 (second-order spatial "
                          "compatibility) or ransac (Open3D's correspondence RANSAC)",
                          json_schema_extra={"enum": list(ESTIMATOR_NAMES)}),
    candidates: str = Form(RansacOptions.candidates, description="correspondences the estimator sees: each "
                           "keypoint's nearest neighbour in descriptor space from both clouds (both), mutual "
                           "nearest neighbours only (mutual), or each keypoint's two nearest from both clouds "
                           "(top2)", json_schema_extra={"enum": list(CANDIDATE_KINDS)}),
    verify: int = Form(RansacOptions.verify, ge=1, le=MAX_VERIFY, description="distinct estimator hypotheses scored "
                       "on the clouds (overlap, free space) before the best is refined; 1: the estimator's best alone"),
    distance: float = Form(0.05, gt=0, le=10.0, description="inlier distance of every fit and verdict, metres"),
    max_iterations: int = Form(50_000, ge=1, le=10_000_000),
    confidence: float = Form(0.999, gt=0, le=1),
    seed: int = Form(0, ge=0, lt=2**31, description="RANSAC seed (also seeds keypoint sampling)"),
    icp: bool = Form(True, description="refine the estimator's transform with point-to-plane ICP on the clouds' canonical "
                                       "samples (kept only when it does not lower the fit); false: the estimator's "
                                       "transform, counted as found only if ICP would move it by at most 15 degrees / 30 cm"),
    free_space_check: bool = Form(True, description="count a pose as found only if it puts at most 8 % of either cloud "
                                                    "in space the other's sensor saw empty; false for clouds not in "
                                                    "their sensor's frame (e.g. already in a world frame)"),
    options: DescribeOptions = Depends(describe_options),
    state: ServiceState = Depends(get_state),
    lm: LoadedModel = Depends(get_model),
):
    s = state.settings
    check_num_keypoints(num_keypoints, s)
    default_count = min(s.default_register_keypoints, s.max_keypoints)
    opts = RansacOptions(distance=distance, max_iterations=max_iterations, confidence=confidence, seed=seed,
                         estimator=estimator, candidates=candidates, verify=verify)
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
        timing = timer.result(render=ms(stats.render_s), network=ms(stats.network_s),
                              **{stage: ms(v) for stage, v in result.timing_s.items()})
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
        ransac=asdict(opts), estimator=result.extra["estimator"], icp=result.icp, model=model_ref(lm), warnings=warnings,
        timing_ms=timing,
    )
