"""Baseline descriptors computed on the same keypoints as mvdesc.

FPFH (Rusu et al., 2009) with Open3D: each keypoint's histogram is computed from the
keypoints plus the cloud downsampled on a ``voxel`` grid, within ``radius`` (at most
``max_nn`` neighbours), using the same normals as mvdesc (the cloud's, 30-NN facing the
sensor) -- Open3D's own 3DMatch recipe is voxel 0.025 m, radius 5 x voxel, 100 neighbours.
"""

from __future__ import annotations

import numpy as np

from .cloud import PointCloud, check_keypoints


def fpfh(cloud: PointCloud, keypoints, voxel: float = 0.025, radius: float = 0.125, max_nn: int = 100) -> np.ndarray:
    """(K, 33) float32 FPFH descriptors of ``keypoints`` (rows in keypoint order)."""
    import open3d as o3d

    if cloud.normals is None:
        raise ValueError("fpfh needs a cloud with normals (see mvdesc.cloud.with_normals)")
    kp = check_keypoints(keypoints, len(cloud))
    full = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points.astype(np.float64)))
    full.normals = o3d.utility.Vector3dVector(cloud.normals.astype(np.float64))
    down = full.voxel_down_sample(voxel)
    down.normalize_normals()
    pts = np.concatenate([cloud.points[kp].astype(np.float64), np.asarray(down.points)])
    nrm = np.concatenate([cloud.normals[kp].astype(np.float64), np.asarray(down.normals)])
    both = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    both.normals = o3d.utility.Vector3dVector(nrm)
    feat = o3d.pipelines.registration.compute_fpfh_feature(
        both, o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn)
    )
    return np.asarray(feat.data, dtype=np.float32).T[: len(kp)].copy()
