"""Typed results with numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class DescribeResult:
    """``descriptors``: (K, dim) float32, rows in ``keypoints`` order; ``keypoints``: (K,) int64."""

    descriptors: np.ndarray
    keypoints: np.ndarray
    dim: int
    model: str
    seed: int | None = None
    warnings: list[str] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "DescribeResult":
        desc = np.asarray(d["descriptors"], dtype=np.float32).reshape(-1, int(d["dim"]))
        return cls(desc, np.asarray(d["keypoints"], dtype=np.int64), int(d["dim"]), d["model"]["id"],
                   d.get("seed"), list(d.get("warnings", [])), dict(d.get("timing_ms", {})))


@dataclass(frozen=True)
class Registration:
    """``transformation``: (4, 4) float64 mapping source into target's frame; ``correspondences``:
    (C, 2) int64 point indices (source, target); ``inliers``: indices into ``correspondences``.

    ``success`` is False when the server found no registration: ``reason`` is then
    ``too_few_correspondences``, ``degenerate_correspondences``, ``ransac_no_consensus`` or
    ``insufficient_evidence`` and
    ``transformation`` the identity. ``confidence`` (0-1) and ``evidence`` say how well the
    transform found is supported.
    ``transform_source``: the estimator (``sc2`` or ``ransac``), ``icp`` or ``none``; ``stages``:
    ``{"estimator": ..., "icp": ...}`` with each stage's transform and fit (ICP is kept only when it
    does not lower the fit); ``estimator``: what the estimator did (name, candidates, counts)."""

    transformation: np.ndarray
    fitness: float
    inlier_rmse: float
    correspondences: np.ndarray
    inliers: np.ndarray
    num_correspondences: int
    num_inliers: int
    seed: int
    source_keypoints: np.ndarray
    target_keypoints: np.ndarray
    model: str
    ransac: dict[str, Any] = field(default_factory=dict)
    estimator: dict[str, Any] = field(default_factory=dict)
    icp: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    timing_ms: dict[str, float] = field(default_factory=dict)
    success: bool = True
    reason: str | None = None
    message: str = ""
    transform_source: str = "sc2"
    stages: dict[str, Any] = field(default_factory=dict)
    confidence: float = 0.0
    evidence: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Registration":
        return cls(
            transformation=np.asarray(d["transformation"], dtype=np.float64).reshape(4, 4),
            fitness=float(d["fitness"]), inlier_rmse=float(d["inlier_rmse"]),
            correspondences=np.asarray(d["correspondences"], dtype=np.int64).reshape(-1, 2),
            inliers=np.asarray(d["inliers"], dtype=np.int64),
            num_correspondences=int(d["num_correspondences"]), num_inliers=int(d["num_inliers"]), seed=int(d["seed"]),
            source_keypoints=np.asarray(d["source_keypoints"], dtype=np.int64),
            target_keypoints=np.asarray(d["target_keypoints"], dtype=np.int64),
            model=d["model"]["id"], ransac=dict(d.get("ransac", {})), estimator=dict(d.get("estimator") or {}),
            icp=d.get("icp"),
            warnings=list(d.get("warnings", [])), timing_ms=dict(d.get("timing_ms", {})),
            success=bool(d.get("success", True)), reason=d.get("reason"), message=str(d.get("message", "")),
            transform_source=str(d.get("transform_source", "none")), stages=dict(d.get("stages") or {}),
            confidence=float(d.get("confidence", 0.0)), evidence=d.get("evidence"),
        )
