"""Response schemas (JSON). Arrays are plain lists; the SDK turns them into numpy arrays."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class ErrorBody(BaseModel):
    code: str = Field(description="stable machine-readable reason, e.g. keypoint_out_of_range")
    message: str


class ErrorResponse(BaseModel):
    error: ErrorBody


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


class RegisterResponse(BaseModel):
    transformation: list[list[float]] = Field(description="4x4 rigid transform mapping source into target's frame")
    fitness: float = Field(description="num_inliers / num_correspondences")
    inlier_rmse: float = Field(description="RMSE of the inlier residuals, metres")
    correspondences: list[list[int]] = Field(description="pairs [source point index, target point index]")
    inliers: list[int] = Field(description="indices into correspondences")
    num_correspondences: int
    num_inliers: int
    seed: int
    source_keypoints: list[int]
    target_keypoints: list[int]
    ransac: dict[str, Any]
    icp: dict[str, Any] | None = None
    model: ModelRef
    warnings: list[str] = Field(default_factory=list)
    timing_ms: dict[str, float]


class ModelInfo(BaseModel):
    model: ModelRef
    config: dict[str, Any]
    viewpoints: dict[str, list[float]]
    meta: dict[str, Any]
    device: str
    precision: str


class Health(BaseModel):
    status: str
