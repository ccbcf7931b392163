"""The renderer's input for a cloud's keypoints (:func:`view_input`): the one function
:func:`~mvdesc.inference.describe` and training draw their views through, so that what a model
sees when trained is what it sees when used."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ModelConfig
from ..ops.frames import tangent_axes
from ..ops.neighbours import NeighbourSearch
from ..ops.normals import DEFAULT_KNN, normals_near, with_normals
from ..ops.radii import point_radii
from ..ops.sampling import voxel_centroids
from ..pointcloud import PointCloud


@dataclass(frozen=True)
class ViewInput:
    """What the renderer draws for K keypoints: the drawn cloud ``points`` (M, 3) float32
    metres (the canonical sample of the cloud, or the cloud itself), its world point radii
    ``radii`` (M,) float32 metres (before the renderer's radius ratio), and the keypoints'
    ``centres`` (K, 3) and unit ``normals`` (K, 3) float32 (facing the sensor)."""

    points: np.ndarray
    radii: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    ups: np.ndarray | None = None


def frame_radius(cfg: ModelConfig, frame: str | None = None, radius: float | None = None) -> float | None:
    """:func:`view_input`'s ``frame_radius`` for a model of config ``cfg``: the local frame's
    neighbourhood in metres, None for the up frame. ``frame`` / ``radius``: a request's choice
    (None: the model's own, the frame it was trained in)."""
    frame = cfg.frame if frame is None else frame
    if frame != "local":
        return None
    return cfg.frame_radius if radius is None else float(radius)


@dataclass(frozen=True)
class DrawnCloud:
    """The keypoint-independent part of :func:`view_input`: the drawn ``points`` (M, 3) metres
    (float32 when sampled; else the cloud's own), their world ``radii`` (M,) float32 metres and
    the neighbour ``search`` over them."""

    points: np.ndarray
    radii: np.ndarray
    search: NeighbourSearch


def drawn_cloud(cloud: PointCloud, *, voxel_size: float, radius: float | str, compiled: bool = True) -> DrawnCloud:
    """What :func:`view_input` draws of ``cloud`` whatever the keypoints (sampled at ``voxel_size``,
    0: the points as given; ``compiled`` as there), for reuse across keypoint sets."""
    drawn = voxel_centroids(cloud.points, voxel_size, compiled=compiled) if voxel_size > 0 else cloud.points
    return DrawnCloud(drawn, point_radii(drawn, radius), NeighbourSearch(drawn))


def view_input(cloud: PointCloud, keypoints: np.ndarray, *, voxel_size: float, radius: float | str,
               knn: int = DEFAULT_KNN, sensor_origin=(0.0, 0.0, 0.0), whole_cloud_normals: bool = False,
               frame_radius: float | None = None, compiled: bool = True, drawn: DrawnCloud | None = None) -> ViewInput:
    """The renderer's input for ``keypoints`` (K,) (checked indices) of ``cloud``; the one
    function :func:`describe` and training use.

    The drawn cloud is :func:`~mvdesc.ops.sampling.voxel_centroids` of the points at
    ``voxel_size`` (0: the points as given). Each keypoint is drawn at its own position. Its
    normal is the cloud's own when the cloud has normals; else the PCA normal of the ``knn``
    drawn points nearest to it, facing ``sensor_origin`` (with no sampling, exactly the normal
    :func:`~mvdesc.ops.normals.estimate_normals` gives that point). ``whole_cloud_normals`` estimates
    every point's normal first (the reference path; needs ``voxel_size`` 0). ``frame_radius``
    (metres): also each keypoint's own frame reference ``ups`` (K, 3) float32,
    :func:`~mvdesc.ops.frames.tangent_axes` of the drawn points (None: the checkpoint's up).
    ``compiled`` False samples with the numpy path (the same bits, no numba set-up). ``drawn``:
    :func:`drawn_cloud` of this cloud at the same ``voxel_size`` and ``radius``, built before
    (the same bits)."""
    kp = np.asarray(keypoints, dtype=np.int64)
    centres = np.ascontiguousarray(cloud.points[kp], dtype=np.float32)
    if drawn is None:
        drawn = drawn_cloud(cloud, voxel_size=voxel_size, radius=radius, compiled=compiled)
    # one search of the drawn points for both the normals and the frames
    search, points = drawn.search, drawn.points
    if whole_cloud_normals:
        if voxel_size > 0:
            raise ValueError("whole-cloud normals are the unsampled reference path")
        normals = with_normals(cloud, knn=knn, sensor_origin=sensor_origin).normals[kp]
    elif cloud.normals is not None:
        normals = cloud.normals[kp]
    else:
        normals = normals_near(points, centres, knn, sensor_origin, search=search)
    normals = np.ascontiguousarray(normals, dtype=np.float32)
    ups = None if frame_radius is None else tangent_axes(points, centres, normals, frame_radius, search=search)
    return ViewInput(np.ascontiguousarray(points, dtype=np.float32), drawn.radii, centres, normals, ups)
