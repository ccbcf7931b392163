"""Surface normals: PCA of each point's nearest neighbours (Open3D's, for its tie-breaking),
turned to face the sensor. Unit vectors, float32; positions in metres."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._open3d import open3d
from ..errors import InputError
from ..pointcloud import PointCloud
from .neighbours import NeighbourSearch

DEFAULT_KNN = 30


def estimate_normals(
    points: np.ndarray, knn: int = DEFAULT_KNN, sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Open3D PCA normals from ``knn`` nearest neighbours, oriented toward ``sensor_origin``.
    (N, 3) -> (N, 3) float32 unit vectors."""
    if knn < 3:
        raise InputError("bad_parameter", "knn must be at least 3")
    o3d = open3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=knn))
    pcd.orient_normals_towards_camera_location(np.asarray(sensor_origin, dtype=np.float64).reshape(3))
    nrm = np.asarray(pcd.normals, dtype=np.float64)
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    return (nrm / np.maximum(length, 1e-12)).astype(np.float32)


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


def point_tree(points: np.ndarray):
    """Open3D's KD-tree of ``points`` (N, 3) metres, for :func:`normals_near` and
    :func:`~mvdesc.ops.frames.tangent_axes` over the same points."""
    o3d = open3d()
    return o3d.geometry.KDTreeFlann(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64))))


def normals_near(
    points: np.ndarray, positions: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0), tree=None,
) -> np.ndarray:
    """Surface normals of the cloud ``points`` at ``positions``: PCA of the ``knn`` points
    nearest to each position (float64), the eigenvector of the smallest eigenvalue, turned to
    face ``sensor_origin``. A position that is a point of the cloud gets exactly
    :func:`estimate_normals`'s normal of that point. The neighbours are Open3D's KD-tree's
    (:class:`~mvdesc.ops.neighbours.NeighbourSearch`): on gridded scans many neighbours are tied
    in distance, and another tree would break the ties differently (and tilt some normals).
    ``tree``: a :class:`~mvdesc.ops.neighbours.NeighbourSearch` or :func:`point_tree` of
    ``points`` when the caller has one.
    ``points`` (N, 3) metres, ``positions`` (K, 3) metres -> (K, 3) float32 unit vectors."""
    if knn < 3:
        raise InputError("bad_parameter", "knn must be at least 3")
    query = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if query.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.float32)
    k = min(knn, points.shape[0])
    search = tree if isinstance(tree, NeighbourSearch) else NeighbourSearch(points, tree)
    nb = search.knn(query, k)
    nbr = points[nb].astype(np.float64)  # (K, k, 3)
    centred = nbr - nbr.mean(axis=1, keepdims=True)
    cov = np.einsum("kni,knj->kij", centred, centred) / k
    _, vecs = np.linalg.eigh(cov)
    nrm = vecs[:, :, 0]  # eigenvalues ascending: the smallest first
    to_sensor = np.asarray(sensor_origin, dtype=np.float64).reshape(1, 3) - query
    flip = (nrm * to_sensor).sum(axis=1) < 0
    nrm[flip] *= -1.0
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    return (nrm / np.maximum(length, 1e-12)).astype(np.float32)


def keypoint_normals(
    cloud: PointCloud, indices: np.ndarray, knn: int = DEFAULT_KNN,
    sensor_origin: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """(K, 3) normals at ``cloud.points[indices]``: the cloud's own, else :func:`normals_at`."""
    if cloud.normals is not None:
        return cloud.normals[np.asarray(indices, dtype=np.int64)]
    return normals_at(cloud.points, indices, knn, sensor_origin)
