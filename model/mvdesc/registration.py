"""The one registration path: mutual matching in descriptor space, Open3D RANSAC, optional ICP.

Direction: every transform maps **source into target's frame** (``p_target = T p_source``).
For a 3DMatch pair ``(i, j)`` with ``gt.log`` ``p_i = T p_j``, source = j and target = i.
All transforms are rigid (no scaling). Distances in metres.
"""

from __future__ import annotations

import threading
from dataclasses import asdict, dataclass, field

import numpy as np

from .cloud import InputError


@dataclass(frozen=True)
class RansacOptions:
    """RANSAC on putative correspondences (Open3D). ``distance``: inlier threshold (m)."""

    distance: float = 0.05
    ransac_n: int = 3
    max_iterations: int = 50_000
    confidence: float = 0.999
    seed: int = 0
    edge_length_check: float = 0.9

    def __post_init__(self) -> None:
        if not (np.isfinite(self.distance) and self.distance > 0):
            raise InputError("bad_parameter", "distance must be a positive number of metres")
        if self.ransac_n < 3:
            raise InputError("bad_parameter", "ransac_n must be at least 3")
        if self.max_iterations < 1:
            raise InputError("bad_parameter", "max_iterations must be at least 1")
        if not 0 < self.confidence <= 1:
            raise InputError("bad_parameter", "confidence must be in (0, 1]")
        if not 0 <= self.seed < 2**31:
            raise InputError("bad_parameter", "seed must be in [0, 2^31)")


@dataclass(frozen=True)
class IcpOptions:
    """Point-to-plane ICP refinement on voxel-downsampled full clouds."""

    distance: float = 0.05
    voxel: float = 0.01
    max_iterations: int = 50


@dataclass
class Registration:
    """Result of :func:`register`.

    ``transformation``: (4, 4) float64, source -> target. ``correspondences``: (C, 2) int64
    rows ``(source keypoint row, target keypoint row)``. ``inliers``: indices into
    ``correspondences`` whose residual under ``transformation`` is below the RANSAC distance.
    ``fitness`` = num_inliers / num_correspondences, ``inlier_rmse`` = RMSE of those residuals (m).
    """

    transformation: np.ndarray
    correspondences: np.ndarray
    inliers: np.ndarray
    fitness: float
    inlier_rmse: float
    seed: int
    icp: dict | None = None
    extra: dict = field(default_factory=dict)

    @property
    def num_correspondences(self) -> int:
        return int(len(self.correspondences))

    @property
    def num_inliers(self) -> int:
        return int(len(self.inliers))

    def summary(self) -> dict:
        """JSON-friendly summary (the CLI's output)."""
        out = {
            "transformation": self.transformation.tolist(),
            "fitness": self.fitness,
            "inlier_rmse": self.inlier_rmse,
            "num_correspondences": self.num_correspondences,
            "num_inliers": self.num_inliers,
            "seed": self.seed,
        }
        if self.icp is not None:
            out["icp"] = self.icp
        out.update(self.extra)
        return out


def mutual_matches(desc_source: np.ndarray, desc_target: np.ndarray) -> np.ndarray:
    """Mutual nearest neighbours in descriptor space (Euclidean).

    ``desc_source``: (Ks, D), ``desc_target``: (Kt, D) -> (C, 2) int64 rows ``(s, t)`` with
    t = NN(s) in target and s = NN(t) in source, sorted by ``s``.
    """
    from scipy.spatial import cKDTree

    ds = np.asarray(desc_source, dtype=np.float32)
    dt = np.asarray(desc_target, dtype=np.float32)
    if len(ds) == 0 or len(dt) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    _, s2t = cKDTree(dt).query(ds, k=1)
    _, t2s = cKDTree(ds).query(dt, k=1)
    s = np.arange(len(ds))
    ok = t2s[s2t] == s
    return np.stack((s[ok], s2t[ok]), axis=1).astype(np.int64)


def residuals(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray) -> np.ndarray:
    """|T s - t| for every correspondence row, metres."""
    if len(corr) == 0:
        return np.zeros(0)
    s = src[corr[:, 0]].astype(np.float64)
    t = tgt[corr[:, 1]].astype(np.float64)
    moved = s @ transformation[:3, :3].T + transformation[:3, 3]
    return np.linalg.norm(moved - t, axis=1)


def _pcd(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


# Open3D's random generator is process-wide: seeding and running RANSAC must not interleave
# between threads, or a concurrent request could change another's hypotheses.
_OPEN3D_RNG_LOCK = threading.Lock()


def ransac(src_kp: np.ndarray, tgt_kp: np.ndarray, corr: np.ndarray, opts: RansacOptions) -> np.ndarray:
    """Open3D correspondence RANSAC, hypotheses scored on the keypoints only. -> (4, 4)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    if len(corr) < opts.ransac_n:
        return np.eye(4)
    checkers = [reg.CorrespondenceCheckerBasedOnDistance(opts.distance)]
    if opts.edge_length_check > 0:
        checkers.insert(0, reg.CorrespondenceCheckerBasedOnEdgeLength(opts.edge_length_check))
    source, target = _pcd(src_kp), _pcd(tgt_kp)
    pairs = o3d.utility.Vector2iVector(np.ascontiguousarray(corr, dtype=np.int32))
    with _OPEN3D_RNG_LOCK:
        o3d.utility.random.seed(int(opts.seed))
        result = reg.registration_ransac_based_on_correspondence(
            source, target, pairs, opts.distance,
            reg.TransformationEstimationPointToPoint(False),  # rigid: never with_scaling
            opts.ransac_n, checkers,
            reg.RANSACConvergenceCriteria(opts.max_iterations, opts.confidence),
        )
    return np.asarray(result.transformation, dtype=np.float64).copy()


def icp_refine(
    source: np.ndarray, target: np.ndarray, target_normals: np.ndarray | None, init: np.ndarray, opts: IcpOptions
) -> tuple[np.ndarray, dict]:
    """Point-to-plane ICP of the full clouds (voxel-downsampled), starting from ``init``."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    src = _pcd(source).voxel_down_sample(opts.voxel) if opts.voxel > 0 else _pcd(source)
    tgt = _pcd(target, target_normals)
    if opts.voxel > 0:
        tgt = tgt.voxel_down_sample(opts.voxel)
    if not tgt.has_normals():
        tgt.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=30))
    else:
        tgt.normalize_normals()
    res = reg.registration_icp(
        src, tgt, opts.distance, init, reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=opts.max_iterations),
    )
    info = {"fitness": float(res.fitness), "inlier_rmse": float(res.inlier_rmse), "voxel": opts.voxel, "distance": opts.distance}
    return np.asarray(res.transformation, dtype=np.float64).copy(), info


def register(
    source_keypoints: np.ndarray,
    target_keypoints: np.ndarray,
    source_descriptors: np.ndarray,
    target_descriptors: np.ndarray,
    ransac_options: RansacOptions | None = None,
    icp: IcpOptions | None = None,
    source_cloud: np.ndarray | None = None,
    target_cloud: np.ndarray | None = None,
    target_normals: np.ndarray | None = None,
) -> Registration:
    """Register source onto target from keypoint coordinates (Ks, 3), (Kt, 3) and their
    descriptors (Ks, D), (Kt, D). ICP (when ``icp`` is given) needs the full clouds."""
    opts = ransac_options or RansacOptions()
    src = np.asarray(source_keypoints, dtype=np.float64)
    tgt = np.asarray(target_keypoints, dtype=np.float64)
    if len(src) != len(source_descriptors) or len(tgt) != len(target_descriptors):
        raise InputError("bad_parameter", "each keypoint needs exactly one descriptor")
    corr = mutual_matches(source_descriptors, target_descriptors)
    transform = ransac(src, tgt, corr, opts)
    icp_info = None
    if icp is not None:
        if source_cloud is None or target_cloud is None:
            raise InputError("bad_parameter", "ICP refinement needs the full source and target clouds")
        transform, icp_info = icp_refine(source_cloud, target_cloud, target_normals, transform, icp)
    res = residuals(src, tgt, corr, transform)
    inl = np.nonzero(res < opts.distance)[0].astype(np.int64)
    fitness = float(len(inl) / len(corr)) if len(corr) else 0.0
    rmse = float(np.sqrt(np.mean(res[inl] ** 2))) if len(inl) else 0.0
    return Registration(
        transformation=transform, correspondences=corr, inliers=inl, fitness=fitness, inlier_rmse=rmse,
        seed=opts.seed, icp=icp_info, extra={"ransac": asdict(opts)},
    )


def rotation_error_deg(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Angle of ``R_truth^T R_estimate`` in degrees."""
    r = truth[:3, :3].T @ estimate[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def translation_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """|t_estimate - t_truth| in metres."""
    return float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))
