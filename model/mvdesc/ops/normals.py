"""Surface normals: PCA of each point's nearest neighbours, turned to face the sensor, as Open3D's
``estimate_normals`` makes them (the same 30 neighbours, the same orientation rule), with
neighbours tied in distance taken by the lower index (:class:`~mvdesc.ops.neighbours.NeighbourSearch`).
Unit vectors, float32; positions in metres."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..pointcloud import PointCloud
from .neighbours import NeighbourSearch

DEFAULT_KNN = 30


def estimate_normals(
    points: np.ndarray, knn: int = DEFAULT_KNN, sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Every point's PCA normal from its ``knn`` nearest neighbours (itself included), oriented
    toward ``sensor_origin`` (:func:`normals_near` at the points' own positions).
    (N, 3) -> (N, 3) float32 unit vectors."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return normals_near(pts, pts, knn, sensor_origin)


def with_normals(
    cloud: PointCloud, knn: int = DEFAULT_KNN, sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
) -> PointCloud:
    """The cloud with normals: its own if it has them, else estimated and oriented."""
    if cloud.normals is not None:
        return cloud
    return replace(cloud, normals=estimate_normals(cloud.points, knn, sensor_origin), normals_source="estimated")


def normals_at(
    points: np.ndarray, indices: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Normals of ``points[indices]`` alone, the way :func:`estimate_normals` makes them for
    every point (:func:`normals_near` at those points' own positions).
    ``points`` (N, 3) metres, ``indices`` (K,) -> (K, 3) float32 unit vectors."""
    idx = np.asarray(indices, dtype=np.int64)
    return normals_near(points, points[idx], knn, sensor_origin)


# queries whose neighbourhoods (float64, k x 3 each) are held at once
CHUNK = 32768


def normals_near(
    points: np.ndarray, positions: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0), search: NeighbourSearch | None = None,
) -> np.ndarray:
    """Surface normals of the cloud ``points`` at ``positions``: PCA of the ``knn`` points
    nearest to each position (float64, nearest first, ties by the lower index), the eigenvector
    of the smallest eigenvalue, turned to face ``sensor_origin``. A position that is a point of
    the cloud gets exactly :func:`estimate_normals`'s normal of that point. ``search``: a
    :class:`~mvdesc.ops.neighbours.NeighbourSearch` of ``points`` when the caller has one.
    ``points`` (N, 3) metres, ``positions`` (K, 3) metres -> (K, 3) float32 unit vectors."""
    if knn < 3:
        raise InputError("bad_parameter", "knn must be at least 3")
    query = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if query.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.float32)
    k = min(knn, pts.shape[0])
    search = search if search is not None else NeighbourSearch(pts)
    out = np.empty((len(query), 3), np.float32)
    origin = np.asarray(sensor_origin, dtype=np.float64).reshape(1, 3)
    for a in range(0, len(query), CHUNK):
        q = query[a:a + CHUNK]
        nbr = pts[search.knn(q, k)]  # (K, k, 3)
        centred = nbr - nbr.mean(axis=1, keepdims=True)
        cov = np.einsum("kni,knj->kij", centred, centred) / k
        _, vecs = np.linalg.eigh(cov)
        nrm = vecs[:, :, 0]  # eigenvalues ascending: the smallest first
        flip = (nrm * (origin - q)).sum(axis=1) < 0
        nrm[flip] *= -1.0
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        out[a:a + CHUNK] = nrm / np.maximum(length, 1e-12)
    return out


def keypoint_normals(
    cloud: PointCloud, indices: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """(K, 3) normals at ``cloud.points[indices]``: the cloud's own, else :func:`normals_at`."""
    if cloud.normals is not None:
        return cloud.normals[np.asarray(indices, dtype=np.int64)]
    return normals_at(cloud.points, indices, knn, sensor_origin)
