"""Benchmark variants: plain, rotated (every fragment gets its own random rotation about the
origin, seeded), sparse (keep the keypoints, keep a share of the other points, seeded) and
voxel (the fragment downsampled on a ``voxel`` grid -- 2.5 cm is the input FCGF, Predator and
GeoTransformer are evaluated on -- with the keypoints drawn from the downsampled cloud, seeded;
or, ``keypoints="moved"``, the requested keypoints moved to the downsampled point of their cell,
repeats dropped: the same places as the full-resolution run, so the two compare like for like,
where drawn keypoints spread evenly over the surface instead of following the scan's density).

``apply`` returns the changed cloud, the keypoints' indices in it and the 4x4 rotation used,
so results can be mapped back: a transform estimated between variant clouds ``T'`` corresponds
to ``R_i^-1 T' R_j`` between the original fragments.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..ops.sampling import voxel_cells, voxel_means
from ..pointcloud import PointCloud


@dataclass(frozen=True)
class Variant:
    kind: str = "plain"  # plain | rotated | sparse | voxel
    keep: float = 1.0  # sparse: share of the non-keypoint points kept
    seed: int = 0
    voxel: float = 0.025  # voxel: the grid (metres)
    keypoints: str = "drawn"  # voxel: drawn from the downsampled cloud, or the requested ones moved

    def __post_init__(self) -> None:
        if self.kind not in ("plain", "rotated", "sparse", "voxel"):
            raise ValueError(f"unknown variant {self.kind!r}")
        if self.keypoints not in ("drawn", "moved") or (self.keypoints == "moved" and self.kind != "voxel"):
            raise ValueError("keypoints is 'drawn', or 'moved' for a voxel variant")
        if self.kind == "sparse" and not 0 < self.keep < 1:
            raise ValueError("sparse variants keep a share in (0, 1) of the points")
        if self.kind == "voxel" and not self.voxel > 0:
            raise ValueError("voxel variants need a voxel size > 0 (metres)")

    @property
    def key(self) -> str:
        if self.kind == "plain":
            return "plain"
        if self.kind == "rotated":
            return f"rotated-s{self.seed}"
        if self.kind == "voxel":
            return f"voxel{self.voxel:g}-moved" if self.keypoints == "moved" else f"voxel{self.voxel:g}-s{self.seed}"
        return f"sparse{self.keep:g}-s{self.seed}"

    @property
    def keypoint_independent(self) -> bool:
        """Whether the changed cloud and keypoints extend consistently whichever keypoints are
        asked for (plain, rotated); a sparse variant keeps the keypoints themselves, so its cloud
        depends on them, and a voxel variant draws its own keypoints, so only the same request
        reuses a cached run."""
        return self.kind in ("plain", "rotated")

    def _rng(self, scene: str, fragment: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, zlib.crc32(scene.encode()), fragment])

    def rotation(self, scene: str, fragment: int) -> np.ndarray:
        """4x4 rotation of this fragment (identity unless rotated): Euler xyz uniform in [0, 2 pi)."""
        t = np.eye(4)
        if self.kind == "rotated":
            t[:3, :3] = Rotation.from_euler("xyz", self._rng(scene, fragment).uniform(0, 2 * np.pi, 3)).as_matrix()
        return t

    def apply(self, scene: str, fragment: int, cloud: PointCloud, keypoints: np.ndarray) -> tuple[PointCloud, np.ndarray, np.ndarray]:
        rot = self.rotation(scene, fragment)
        if self.kind == "rotated":
            r = rot[:3, :3]
            pts = (cloud.points.astype(np.float64) @ r.T).astype(np.float32)
            nrm = None if cloud.normals is None else (cloud.normals.astype(np.float64) @ r.T).astype(np.float32)
            return PointCloud(pts, nrm, cloud.normals_source), keypoints, rot
        if self.kind == "voxel":
            points, normals = voxel_means(cloud.points, self.voxel, cloud.normals)
            if normals is not None:
                normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
            if self.keypoints == "moved":
                cell = voxel_cells(cloud.points, self.voxel)[np.asarray(keypoints, dtype=np.int64)]
                _, first = np.unique(cell, return_index=True)
                return PointCloud(points, normals, cloud.normals_source if normals is not None else None), \
                    cell[np.sort(first)], rot
            count = min(len(keypoints), len(points))
            vkp = self._rng(scene, fragment).permutation(len(points))[:count]  # any prefix is a random subset
            return PointCloud(points, normals, cloud.normals_source if normals is not None else None), vkp, rot
        if self.kind == "sparse":
            n = len(cloud)
            is_kp = np.zeros(n, dtype=bool)
            is_kp[keypoints] = True
            others = np.nonzero(~is_kp)[0]
            kept = self._rng(scene, fragment).choice(others, size=int(round(self.keep * len(others))), replace=False)
            keep = np.sort(np.concatenate([np.unique(keypoints), kept]))
            new_index = np.full(n, -1, dtype=np.int64)
            new_index[keep] = np.arange(len(keep))
            nrm = None if cloud.normals is None else cloud.normals[keep]
            return PointCloud(cloud.points[keep], nrm, cloud.normals_source), new_index[keypoints], rot
        return cloud, keypoints, rot
