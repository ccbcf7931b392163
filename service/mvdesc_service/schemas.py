"""Response schemas (JSON). Arrays are plain lists; the SDK turns them into numpy arrays."""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

from pydantic import BaseModel, Field

from .errors import STATUS


class ErrorBody(BaseModel):
    code: str = Field(description="stable machine-readable reason, e.g. keypoint_out_of_range")
    message: str


class ErrorResponse(BaseModel):
    error: ErrorBody


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error statuses an endpoint can answer: each in the one error
    shape, described by the stable codes that give that status."""
    out: dict[int | str, dict[str, Any]] = {}
    for status in statuses:
        codes = ", ".join(code for code, s in STATUS.items() if s == status)
        out[status] = {"model": ErrorResponse, "description": f"{HTTPStatus(status).phrase}: {codes}"}
        if status == 503:
            out[status]["headers"] = {"Retry-After": {"description": "seconds to wait (sent with overloaded)",
                                                      "schema": {"type": "integer"}}}
    return out


class ModelRef(BaseModel):
    id: str = Field(description="mvdesc-<first 12 hex of sha256>")
    sha256: str


class DescribeResponse(BaseModel):
    descriptors: list[list[float]] = Field(description="K x dim, rows in keypoint order, unit length")
    keypoints: list[int] = Field(description="the K point indices described (given or sampled)")
    dim: int
    model: ModelRef
    seed: int | None = Field(None, description="sampling seed when the server chose the keypoints")
    warnings: list[str] = Field(default_factory=list)
    timing_ms: dict[str, float]


class StageFit(BaseModel):
    transformation: list[list[float]] = Field(description="4x4 transform of this stage, source -> target")
    num_inliers: int = Field(description="keypoint correspondences within the inlier distance under it")
    fitness: float = Field(description="num_inliers / num_correspondences")
    inlier_rmse: float = Field(description="RMSE of those residuals, metres")


class Stages(BaseModel):
    estimator: StageFit | None = Field(None, description="the estimator's transform and fit (null when it found none)")
    icp: dict[str, Any] | None = Field(
        None, description="ICP stage when requested: accepted, reason (icp_diverged / icp_worse / a failure that "
                          "skipped it), keypoints (its StageFit), cloud (fitness and inlier_rmse before/after on the "
                          "downsampled clouds at the ICP distance, and under 'fine' at the last ICP scale's)")


class RegisterResponse(BaseModel):
    success: bool = Field(description="false when no registration was found: then reason says why and "
                                      "transformation is the identity")
    reason: str | None = Field(None, description="too_few_correspondences, degenerate_correspondences, "
                                                 "ransac_no_consensus or insufficient_evidence when success is false")
    message: str = Field("", description="the reason in words")
    transformation: list[list[float]] = Field(description="4x4 rigid transform mapping source into target's frame")
    transform_source: str = Field(description="which stage produced transformation: the estimator (sc2 or ransac), "
                                              "icp, or none")
    confidence: float = Field(0.0, description="1 - the chance that random matches support a transform this well "
                                               "(0 when no transform was found)")
    evidence: dict[str, Any] | None = Field(None, description="what the success verdict weighed: inliers, "
                                                              "correspondences, sample, chance_inliers, overlap, free_space")
    fitness: float = Field(description="num_inliers / num_correspondences, for the returned transformation")
    inlier_rmse: float = Field(description="RMSE of the inlier residuals, metres")
    correspondences: list[list[int]] = Field(description="pairs [source point index, target point index]")
    inliers: list[int] = Field(description="indices into correspondences")
    num_correspondences: int
    num_inliers: int
    seed: int
    source_keypoints: list[int]
    target_keypoints: list[int]
    stages: Stages
    ransac: dict[str, Any] = Field(description="the registration options used (estimator, candidates, RANSAC's and "
                                               "SC2's settings)")
    estimator: dict[str, Any] = Field(description="what the estimator did: name, candidates, candidates_left_out (beyond "
                                                  "its cap, the farthest in descriptor space), hypotheses and its own "
                                                  "counts")
    icp: dict[str, Any] | None = Field(None, description="the ICP stage (same as stages.icp), null without icp")
    model: ModelRef
    warnings: list[str] = Field(default_factory=list)
    timing_ms: dict[str, float]


class ModelInfo(BaseModel):
    model: ModelRef
    config: dict[str, Any]
    viewpoints: dict[str, list[float]]
    meta: dict[str, Any]
    device: str
    precision: str  # as configured (MVDESC_PRECISION)
    engine: str  # what the network runs on here, after auto
    network_precision: str  # and in what precision, after auto (int8 for the bundled default on a CPU with AVX2 or better)


class Health(BaseModel):
    status: str
