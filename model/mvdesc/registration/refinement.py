"""ICP refinement of a pose on the full clouds, its keep-or-reject verdict, and how far it moved
the pose.

Clouds (N, 3) metres, transforms (4, 4) source -> target.
"""

from __future__ import annotations

import numpy as np

from ..ops.neighbours import NeighbourSearch, RadiusIndex
from ..ops.normals import normals_near
from .options import IcpOptions
from .pose_errors import rotation_error_deg, translation_error
from .result import StageFit

# ICP stops at a scale once an iteration changes the fitness and the inlier RMSE (m) by less
# than these (Open3D's ICPConvergenceCriteria defaults, so the iterations are the ones it runs)
RELATIVE_FITNESS = 1e-6
RELATIVE_RMSE = 1e-6


def _moved(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    return points @ transform[:3, :3].T + transform[:3, 3]


def _matches(index: RadiusIndex, moved: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ICP's correspondences: each point of ``moved`` (M, 3) with a target point closer than
    ``distance`` m, its nearest (ties by the lower index). (source rows, target rows, squared distances)."""
    idx, d2 = index.nearest_index(moved, distance)
    rows = np.flatnonzero(idx >= 0)
    return rows, idx[rows], d2[rows]


def _fit_of(d2: np.ndarray, count: int) -> tuple[float, float]:
    """Open3D's fitness (share of the ``count`` source points with a correspondence) and inlier
    RMSE (m) of the correspondences' squared distances ``d2``."""
    if not len(d2) or not count:
        return 0.0, 0.0
    return len(d2) / count, float(np.sqrt(d2.sum() / len(d2)))


def _unit_rows(n: np.ndarray) -> np.ndarray:
    """(M, 3) rows as float64 unit vectors; a zero row stays zero."""
    n = np.asarray(n, dtype=np.float64)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


# neighbours of the target sample's normals where the target brings none (the describe default)
ICP_NORMALS_KNN = 30


# share of the target sample past which SampleNormals computes every normal it lacks at once: on a
# pair of high overlap ICP matches most of the target, and one threaded search beats one per iteration
SAMPLE_NORMALS_ALL = 0.5


class SampleNormals:
    """The target sample's normals (:func:`~mvdesc.ops.normals.normals_near`, :data:`ICP_NORMALS_KNN`
    neighbours, unit float64), each computed the first time ICP matches its point. A normal depends
    only on its point and the sample, so these are the values of computing them all, for the
    points ICP uses (on a low-overlap pair, a small share of the target; past
    :data:`SAMPLE_NORMALS_ALL` of it, all of them at once). Indexed like the
    (N, 3) array it stands for: ``normals[rows]`` -> (len(rows), 3)."""

    def __init__(self, points: np.ndarray):
        self.points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self._values = np.zeros((len(self.points), 3))
        self._known = np.zeros(len(self.points), dtype=bool)
        self._search: NeighbourSearch | None = None

    def __len__(self) -> int:
        return len(self.points)

    @property
    def computed(self) -> int:
        """How many normals have been computed so far."""
        return int(self._known.sum())

    def __getitem__(self, rows: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows, dtype=np.int64)
        new = np.unique(rows[~self._known[rows]])
        if len(new) and self.computed + len(new) > SAMPLE_NORMALS_ALL * len(self):
            new = np.flatnonzero(~self._known)  # most of the sample: the rest in one call, not dozens
        if len(new):
            if self._search is None:
                self._search = NeighbourSearch(self.points)
            self._values[new] = _unit_rows(normals_near(self.points, self.points[new], ICP_NORMALS_KNN,
                                                        search=self._search))
            self._known[new] = True
        return self._values[rows]


def euler_transform(x: np.ndarray) -> np.ndarray:
    """The (4, 4) transform of a small-motion vector ``x`` (6,): rotation Rz(x2) Ry(x1) Rx(x0)
    (radians), then translation x3..x5 (m); the parametrisation of the point-to-plane step."""
    (ca, sa), (cb, sb), (cg, sg) = ((np.cos(v), np.sin(v)) for v in x[:3])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    rz = np.array([[cg, -sg, 0.0], [sg, cg, 0.0], [0.0, 0.0, 1.0]])
    out = np.eye(4)
    out[:3, :3] = rz @ ry @ rx
    out[:3, 3] = x[3:]
    return out


def point_to_plane_step(source: np.ndarray, target: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The Gauss-Newton update (4, 4) that moves the matched ``source`` points (M, 3) toward the
    planes of the ``target`` points (M, 3) with unit ``normals`` (M, 3): the least-squares
    solution of the linearised residuals ``((R s + t) - q) . n``. Identity when there is nothing
    to solve (no matches, or a singular system)."""
    if not len(source):
        return np.eye(4)
    r = ((source - target) * normals).sum(axis=1)
    jac = np.concatenate([np.cross(source, normals), normals], axis=1)  # (M, 6)
    try:
        x = np.linalg.solve(jac.T @ jac, -(jac.T @ r))
    except np.linalg.LinAlgError:
        return np.eye(4)
    return euler_transform(x) if np.isfinite(x).all() else np.eye(4)


def point_to_plane_icp(source: np.ndarray, target_index: RadiusIndex, target_normals: np.ndarray | SampleNormals,
                       distance: float, init: np.ndarray, max_iterations: int) -> np.ndarray:
    """Point-to-plane ICP of ``source`` (M, 3) onto the target (``target_index``'s points, with
    unit ``target_normals``: an (N, 3) array or :class:`SampleNormals`, read only at the matched
    rows), correspondences closer than ``distance`` m, from ``init`` (4, 4):
    Open3D's ``registration_icp`` loop (match, step, match again; stop after ``max_iterations``
    or once fitness and inlier RMSE change by less than :data:`RELATIVE_FITNESS` /
    :data:`RELATIVE_RMSE`). Returns the (4, 4) source -> target transform."""
    tgt = target_index.points
    transform = np.asarray(init, dtype=np.float64).copy()
    moved = _moved(source, transform)
    rows, cols, d2 = _matches(target_index, moved, distance)
    fit = _fit_of(d2, len(source))
    for _ in range(max_iterations):
        update = point_to_plane_step(moved[rows], tgt[cols], target_normals[cols])
        transform = update @ transform
        moved = _moved(moved, update)
        rows, cols, d2 = _matches(target_index, moved, distance)
        before, fit = fit, _fit_of(d2, len(source))
        if abs(before[0] - fit[0]) < RELATIVE_FITNESS and abs(before[1] - fit[1]) < RELATIVE_RMSE:
            break
    return transform


def icp_refine(
    source: np.ndarray, target: np.ndarray, target_normals: np.ndarray | None, init: np.ndarray, opts: IcpOptions,
    samples: tuple[np.ndarray, np.ndarray, RadiusIndex] | None = None,
) -> tuple[np.ndarray, dict]:
    """Point-to-plane ICP (:func:`point_to_plane_icp`) of the clouds' canonical samples
    (``opts.voxel``), from ``init``, coarse to fine (``opts.scales`` of ``opts.distance``).
    Target normals: the given ones averaged per voxel, else estimated on the sample where ICP
    matches it (:class:`SampleNormals`). ``samples``: the canonical samples
    at ``opts.voxel`` and a :class:`~mvdesc.ops.neighbours.RadiusIndex` of the target's, where
    the caller has them (the same bits; used when the target has no normals to average).

    Returns the ICP transform and ``{"before": {fitness, inlier_rmse}, "after": {...}, voxel,
    distance, scales, "fine": {distance, before, after}}``: Open3D's fitness (share of sampled
    source points with a target point within ``distance``) and inlier RMSE (m) of ``init`` and of
    the result, on the same clouds at the same distance, so the two can be compared; ``fine``:
    the same at the last (smallest) ICP scale's distance, where the refinement converged.
    """
    from ..ops.sampling import voxel_means

    if samples is not None and target_normals is None:
        src, tgt_pts, index = np.asarray(samples[0], dtype=np.float64), samples[2].points, samples[2]
        tgt_nrm = None
    else:
        src = voxel_means(source, opts.voxel)[0].astype(np.float64)
        tgt_pts, tgt_nrm = voxel_means(target, opts.voxel, target_normals)
        tgt_pts = tgt_pts.astype(np.float64)
        index = RadiusIndex(tgt_pts)
    tgt_nrm = SampleNormals(tgt_pts) if tgt_nrm is None else _unit_rows(tgt_nrm)
    init = np.asarray(init, dtype=np.float64)

    def fit(distance: float, transform: np.ndarray | None) -> dict:
        if transform is None:  # ICP diverged: no fit to speak of
            return {"fitness": 0.0, "inlier_rmse": 0.0}
        fitness, rmse = _fit_of(_matches(index, _moved(src, transform), distance)[2], len(src))
        return {"fitness": fitness, "inlier_rmse": rmse}

    current = init
    for scale in opts.scales:
        current = point_to_plane_icp(src, index, tgt_nrm, opts.distance * scale, current, opts.max_iterations)
        if not np.isfinite(current).all():
            break
    after = current if np.isfinite(current).all() else None
    fine = opts.distance * min(opts.scales)
    info = {
        "before": fit(opts.distance, init), "after": fit(opts.distance, after),
        "voxel": opts.voxel, "distance": opts.distance, "scales": list(opts.scales),
        "fine": {"distance": fine, "before": fit(fine, init), "after": fit(fine, after)},
    }
    return current.copy(), info


# Largest drop of the fitness at the RANSAC distance (share of the source's canonical sample with
# a target point within it) an ICP result may have and still be kept (icp_verdict). Set on the
# validation rooms (benchmarks/studies/success_rule.py, icp_verdict_table; docs/results.md, "Keeping ICP's pose").
ICP_COARSE_SLACK = 0.02


def icp_verdict(transform: np.ndarray, cloud: dict, coarse_slack: float = ICP_COARSE_SLACK) -> str | None:
    """Keep-or-reject rule for an ICP result: None (keep), ``icp_diverged`` or ``icp_worse``.

    ``cloud`` is :func:`icp_refine`'s info. Diverged: a non-finite or non-rigid transform, or no
    point pair left within the distance. Worse, against RANSAC's transform on the same clouds:
    at the last ICP scale's distance (``cloud["fine"]``, where the refinement converged) a lower
    fitness, or the same fitness with a larger inlier RMSE; or at the RANSAC distance a fitness
    lower by more than ``coarse_slack`` (:data:`ICP_COARSE_SLACK`). The fine distance decides
    because a right refinement pulls the surfaces together within it while a pose a degree or a
    few cm off can hold a few more points within the coarse one, so a fitness at the RANSAC
    distance alone would reject right refinements of slightly wrong poses.
    """
    rot = transform[:3, :3]
    rigid = np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.allclose(transform[3], [0, 0, 0, 1])
    after, before = cloud["after"], cloud["before"]
    if not np.isfinite(transform).all() or not rigid or after["fitness"] <= 0:
        return "icp_diverged"
    tol = 1e-9
    if before["fitness"] - after["fitness"] > coarse_slack + tol:
        return "icp_worse"
    fb, fa = cloud["fine"]["before"], cloud["fine"]["after"]
    if fa["fitness"] < fb["fitness"] - tol:
        return "icp_worse"
    if abs(fa["fitness"] - fb["fitness"]) <= tol and fa["inlier_rmse"] > fb["inlier_rmse"] + tol:
        return "icp_worse"
    return None


def refinement_summary(start: np.ndarray, refined: np.ndarray, verdict: str | None, fit: StageFit | None,
                       returned: bool) -> dict | None:
    """How far ICP moved RANSAC's pose (``rotation_deg``, ``translation_m``: the measures of
    :mod:`~mvdesc.registration.pose_errors`) and the keypoint ``inliers`` of the pose it reached;
    None when :func:`icp_verdict` rejected the refinement (it found no better fit, so there is
    no distance to speak of). ``returned``: whether the refined pose is the one returned."""
    if verdict is not None or fit is None:
        return None
    return {"rotation_deg": rotation_error_deg(refined, start), "translation_m": translation_error(refined, start),
            "inliers": fit.num_inliers, "returned": returned}
