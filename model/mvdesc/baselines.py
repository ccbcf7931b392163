"""Baseline descriptors computed on the same keypoints as mvdesc.

FPFH (Rusu et al., 2009) at query points against a support surface
------------------------------------------------------------------
The support surface ``S`` is the cloud downsampled on a ``voxel`` grid (Open3D's
``voxel_down_sample``, normals averaged and renormalised; the normals are mvdesc's own, 30-NN
facing the sensor). Every keypoint ``q`` is described against ``S`` alone:

* its neighbours ``N(q)`` are the at most ``max_nn`` points of ``S`` nearest to ``q`` that lie
  within ``radius`` of it (a point at distance 0, i.e. ``q`` itself when ``q`` is in ``S``, is
  not counted);
* ``SPFH(q)`` is the 33-bin histogram (11 bins each of the angle ``theta``, ``alpha`` and
  ``phi`` of the Darboux-frame pair feature) of ``q`` against ``N(q)``, each pair adding
  ``100 / |N(q)|``;
* ``FPFH(q) = SPFH(q) + normalise(sum_j SPFH_S(p_j) / |q - p_j|^2)``, ``p_j`` in ``N(q)``,
  where ``SPFH_S(p_j)`` is the same histogram of ``p_j`` against its own neighbours in ``S``
  and each 11-bin third of the weighted sum is scaled to total 100.

This is the "search surface" definition (PCL's ``FPFHEstimation`` with ``setSearchSurface``):
a keypoint's descriptor depends on that keypoint and ``S`` only, never on which other
keypoints are asked for. Where a query is itself a point of ``S`` the result is the value
Open3D's ``compute_fpfh_feature(S)`` gives that point (same pair features, bins, weights and
hybrid search; ``tests/evaluation/test_baselines.py`` checks it). Computing FPFH with Open3D on
"keypoints + S" instead, as this module did before, lets other keypoints enter each other's
neighbourhoods (up to ``2 * radius`` away), so the descriptors changed with the keypoint set.

Open3D's own 3DMatch recipe is voxel 0.025 m, radius 5 x voxel (0.125 m), 100 neighbours.
Units: metres. A keypoint with no neighbour in ``S`` within ``radius`` gets the zero vector.
"""

from __future__ import annotations

import os

import numba as nb
import numpy as np

from .ops.keypoints import check_keypoints
from .pointcloud import PointCloud

if "NUMBA_THREADING_LAYER" not in os.environ:  # as mvdesc.render.rasterize: OpenMP first
    nb.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

FPFH_BINS = 11


@nb.njit(cache=True, inline="always")
def _bin(value: float, lo: float, width: float) -> int:
    b = int(np.floor(FPFH_BINS * (value - lo) / width))
    return min(max(b, 0), FPFH_BINS - 1)


@nb.njit(cache=True)
def _pair_hist(p, n, pts, nrm, nbr, out):
    """Add the pair features of point ``p`` (3,), normal ``n`` (3,) against ``pts[nbr]`` (-1 = none;
    never at distance 0, see :func:`_neighbours`) to ``out`` (33,); returns the number of pairs."""
    count = 0
    for k in range(nbr.shape[0]):
        if nbr[k] >= 0:
            count += 1
    if count == 0:
        return 0
    incr = 100.0 / count
    for k in range(nbr.shape[0]):
        j = nbr[k]
        if j < 0:
            continue
        d0 = pts[j, 0] - p[0]
        d1 = pts[j, 1] - p[1]
        d2 = pts[j, 2] - p[2]
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        # Darboux frame on the point whose normal makes the smaller angle with the line
        a1 = (n[0] * d0 + n[1] * d1 + n[2] * d2) / dist
        a2 = (nrm[j, 0] * d0 + nrm[j, 1] * d1 + nrm[j, 2] * d2) / dist
        if np.arccos(abs(a1)) > np.arccos(abs(a2)):
            u0, u1, u2 = nrm[j, 0], nrm[j, 1], nrm[j, 2]
            m0, m1, m2 = n[0], n[1], n[2]
            d0, d1, d2 = -d0, -d1, -d2
            phi = -a2
        else:
            u0, u1, u2 = n[0], n[1], n[2]
            m0, m1, m2 = nrm[j, 0], nrm[j, 1], nrm[j, 2]
            phi = a1
        v0 = d1 * u2 - d2 * u1
        v1 = d2 * u0 - d0 * u2
        v2 = d0 * u1 - d1 * u0
        vn = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if vn == 0.0:
            alpha = 0.0
            theta = 0.0
            phi = 0.0
        else:
            v0 /= vn
            v1 /= vn
            v2 /= vn
            w0 = u1 * v2 - u2 * v1
            w1 = u2 * v0 - u0 * v2
            w2 = u0 * v1 - u1 * v0
            alpha = v0 * m0 + v1 * m1 + v2 * m2
            theta = np.arctan2(w0 * m0 + w1 * m1 + w2 * m2, u0 * m0 + u1 * m1 + u2 * m2)
        out[_bin(theta, -np.pi, 2.0 * np.pi)] += incr
        out[FPFH_BINS + _bin(alpha, -1.0, 2.0)] += incr
        out[2 * FPFH_BINS + _bin(phi, -1.0, 2.0)] += incr
    return count


@nb.njit(parallel=True, cache=True)
def _spfh(pts, nrm, nbr):
    """(N, 33) SPFH of every point of S against its neighbours ``nbr`` (N, K) in S (-1 = none)."""
    out = np.zeros((pts.shape[0], 3 * FPFH_BINS))
    for i in nb.prange(pts.shape[0]):
        _pair_hist(pts[i], nrm[i], pts, nrm, nbr[i], out[i])
    return out


@nb.njit(parallel=True, cache=True)
def _fpfh(q_pts, q_nrm, pts, nrm, nbr, d2, spfh):
    """(Q, 33) FPFH of queries ``q_pts`` (Q, 3) with neighbours ``nbr``/squared distances ``d2``
    (Q, K) in S, given S's SPFH (N, 33)."""
    out = np.zeros((q_pts.shape[0], 3 * FPFH_BINS))
    for i in nb.prange(q_pts.shape[0]):
        own = np.zeros(3 * FPFH_BINS)
        if _pair_hist(q_pts[i], q_nrm[i], pts, nrm, nbr[i], own) == 0:
            continue
        acc = np.zeros(3 * FPFH_BINS)
        sums = np.zeros(3)
        for k in range(nbr.shape[1]):
            j = nbr[i, k]
            if j < 0:
                continue
            for b in range(3 * FPFH_BINS):
                val = spfh[j, b] / d2[i, k]
                acc[b] += val
                sums[b // FPFH_BINS] += val
        for b in range(3 * FPFH_BINS):
            s = sums[b // FPFH_BINS]
            out[i, b] = (acc[b] * (100.0 / s) if s != 0.0 else acc[b]) + own[b]
    return out


def _neighbours(tree, queries: np.ndarray, radius: float, max_nn: int) -> tuple[np.ndarray, np.ndarray]:
    """(Q, K) indices into the tree's points (-1 = none) and squared distances of the at most
    ``max_nn`` nearest points within ``radius`` of each query (Q, 3). A point at distance 0 (the
    query itself, when it is a tree point) takes one of the ``max_nn`` places, as in Open3D's
    hybrid search, but is returned as none: it is never a neighbour."""
    k = min(max_nn, tree.n)
    dist, idx = tree.query(queries, k=k, distance_upper_bound=radius)
    dist = np.asarray(dist, dtype=np.float64).reshape(len(queries), k)
    idx = np.asarray(idx, dtype=np.int64).reshape(len(queries), k)
    missing = ~np.isfinite(dist) | (dist > radius) | (dist == 0.0)
    idx[missing] = -1
    return idx, np.where(missing, np.inf, dist * dist)


def support_surface(cloud: PointCloud, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points and (N, 3) unit normals of ``cloud`` downsampled on a ``voxel`` grid (m)."""
    from ._open3d import open3d

    o3d = open3d()

    full = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points.astype(np.float64)))
    full.normals = o3d.utility.Vector3dVector(cloud.normals.astype(np.float64))
    down = full.voxel_down_sample(voxel)
    down.normalize_normals()
    return np.asarray(down.points).copy(), np.asarray(down.normals).copy()


def fpfh_at(query_points: np.ndarray, query_normals: np.ndarray, surface_points: np.ndarray,
            surface_normals: np.ndarray, radius: float = 0.125, max_nn: int = 100) -> np.ndarray:
    """(Q, 33) float32 FPFH of query points (Q, 3) with unit normals (Q, 3) against a support
    surface (N, 3) + (N, 3), by the definition in this module's docstring (metres)."""
    from scipy.spatial import cKDTree

    if radius <= 0 or max_nn < 1:
        raise ValueError("fpfh needs radius > 0 and max_nn >= 1")
    s_pts = np.ascontiguousarray(surface_points, dtype=np.float64)
    s_nrm = np.ascontiguousarray(surface_normals, dtype=np.float64)
    q_pts = np.ascontiguousarray(query_points, dtype=np.float64).reshape(-1, 3)
    q_nrm = np.ascontiguousarray(query_normals, dtype=np.float64).reshape(-1, 3)
    if len(s_pts) == 0 or len(q_pts) == 0:
        return np.zeros((len(q_pts), 3 * FPFH_BINS), dtype=np.float32)
    tree = cKDTree(s_pts)
    s_nbr, _ = _neighbours(tree, s_pts, radius, max_nn)
    spfh = _spfh(s_pts, s_nrm, s_nbr)
    q_nbr, q_d2 = _neighbours(tree, q_pts, radius, max_nn)
    return _fpfh(q_pts, q_nrm, s_pts, s_nrm, q_nbr, q_d2, spfh).astype(np.float32)


def fpfh(cloud: PointCloud, keypoints, voxel: float = 0.025, radius: float = 0.125, max_nn: int = 100) -> np.ndarray:
    """(K, 33) float32 FPFH descriptors of ``keypoints`` (rows in keypoint order) against the
    cloud downsampled on a ``voxel`` grid; each row depends on its keypoint alone (module doc)."""
    if cloud.normals is None:
        raise ValueError("fpfh needs a cloud with normals (see mvdesc.ops.normals.with_normals)")
    kp = check_keypoints(keypoints, len(cloud))
    s_pts, s_nrm = support_surface(cloud, voxel)
    q_nrm = cloud.normals[kp].astype(np.float64)
    q_nrm /= np.maximum(np.linalg.norm(q_nrm, axis=1, keepdims=True), 1e-12)
    return fpfh_at(cloud.points[kp], q_nrm, s_pts, s_nrm, radius=radius, max_nn=max_nn)


# ---------------------------------------------------------------------------------------------
# Open3D's own global registration pipeline (its tutorial's recipe), the tool users actually run
# beside mvdesc: every voxel of both clouds described by FPFH, feature matching + RANSAC, then
# point-to-plane ICP. Not keypoint-based; compared by registration alone.
# ---------------------------------------------------------------------------------------------

def open3d_global_registration(source: np.ndarray, target: np.ndarray, voxel: float = 0.025,
                               iterations: int = 100_000, confidence: float = 0.999, seed: int = 0,
                               refine: bool = True) -> dict:
    """Register ``source`` (N, 3) onto ``target`` (M, 3) (metres; the result maps source into
    target's frame) as Open3D's global-registration tutorial does: both clouds voxel-
    downsampled at ``voxel``, normals from a ``2 voxel`` radius (30 neighbours), FPFH at
    ``5 voxel`` (100 neighbours) on every voxel, mutual feature matching, RANSAC (3 points,
    inlier distance ``1.5 voxel``, edge-length 0.9 and distance checkers, ``iterations``,
    ``confidence``) seeded and single-threaded (deterministic), then point-to-plane ICP at
    ``0.4 voxel`` when ``refine``. Returns ``transformation`` (4, 4), ``ransac`` (4, 4),
    ``fitness`` / ``inlier_rmse`` (Open3D's, of the returned transform), the voxel counts and
    timings (s)."""
    import time

    from ._open3d import open3d

    o3d = open3d()

    reg = o3d.pipelines.registration
    t0 = time.perf_counter()

    def prepare(points):
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
        down = pcd.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        feat = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        return down, feat

    src, src_f = prepare(source)
    tgt, tgt_f = prepare(target)
    t1 = time.perf_counter()
    dist = 1.5 * voxel
    from .registration import _OPEN3D_RNG_LOCK  # Open3D's generator and thread limit are process-wide

    with _OPEN3D_RNG_LOCK:
        previous = o3d.utility.get_max_threads()
        o3d.utility.set_max_threads(1)
        try:
            o3d.utility.random.seed(int(seed))
            coarse = reg.registration_ransac_based_on_feature_matching(
                src, tgt, src_f, tgt_f, True, dist, reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
                reg.RANSACConvergenceCriteria(iterations, confidence))
        finally:
            o3d.utility.set_max_threads(previous)
    t2 = time.perf_counter()
    result = coarse
    if refine:
        result = reg.registration_icp(src, tgt, 0.4 * voxel, coarse.transformation,
                                      reg.TransformationEstimationPointToPlane())
    t3 = time.perf_counter()
    return {"transformation": np.asarray(result.transformation, dtype=np.float64).copy(),
            "ransac": np.asarray(coarse.transformation, dtype=np.float64).copy(),
            "fitness": float(result.fitness), "inlier_rmse": float(result.inlier_rmse),
            "source_voxels": len(src.points), "target_voxels": len(tgt.points),
            "timing_s": {"features": t1 - t0, "ransac": t2 - t1, "icp": t3 - t2, "total": t3 - t0}}
