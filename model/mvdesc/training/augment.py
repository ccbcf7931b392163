"""Augmentations of a training fragment that match what users send: the cloud turned about
its sensor (full SO(3), or about gravity), made sparser (voxel downsampling, random
subsampling) and noisier, each fragment of a pair independently.

Everything is drawn once per fragment and step from the step's generator
(:func:`draw_augmentation`), then applied by the pure :func:`augment_fragment`; the keypoints
stay in the augmented cloud (as a user's keypoints are points of the cloud they send), so the
pair's point correspondences -- and, moved by the two rotations, its ground truth -- stay right.
The result goes through the one inference input function (:func:`mvdesc.inference.view_input`),
which applies the model's canonical sampling exactly as ``describe`` does.

Shapes: ``N`` points, ``K`` keypoints; metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..ops.sampling import voxel_centroids
from ..pointcloud import PointCloud


@dataclass(frozen=True)
class AugmentSettings:
    """Probabilities and ranges of the augmentations (all off by default).

    ``so3``: share of fragments turned by a uniform random rotation; ``gravity``: share of the
    others turned about ``gravity_axis`` (fragment frame; the camera's up, -y, for RGB-D
    fragments in their first camera's frame) by a uniform angle. ``voxel``: share voxel-
    downsampled (centroids) at a size uniform in ``voxel_range``; ``keep``: share randomly
    subsampled to a fraction uniform in ``keep_range``; ``noise_max``: Gaussian noise of a
    standard deviation uniform in [0, noise_max] on every point (keypoints included)."""

    so3: float = 0.0
    gravity: float = 0.0
    gravity_axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    voxel: float = 0.0
    voxel_range: tuple[float, float] = (0.01, 0.03)
    keep: float = 0.0
    keep_range: tuple[float, float] = (0.3, 1.0)
    noise_max: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.so3 or self.gravity or self.voxel or self.keep or self.noise_max)


@dataclass(frozen=True)
class Augmentation:
    """What one fragment gets: ``rotation`` (3, 3) about the sensor (the frame's origin),
    ``voxel`` (metres, 0: none), ``keep`` (share kept, 1: all), ``noise`` (metres, 0: none),
    ``seed`` of the subsampling and noise draws."""

    rotation: np.ndarray
    voxel: float = 0.0
    keep: float = 1.0
    noise: float = 0.0
    seed: int = 0

    @staticmethod
    def identity() -> "Augmentation":
        return Augmentation(np.eye(3))


def uniform_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation (3, 3) uniform on SO(3) (a normalised Gaussian quaternion)."""
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def axis_rotation(axis, angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` radians about the unit direction of ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def draw_augmentation(rng: np.random.Generator, s: AugmentSettings) -> Augmentation:
    """One fragment's augmentation drawn from ``rng`` (a fixed number of draws whatever is
    chosen, so one fragment's choice never shifts the next one's)."""
    u = rng.random(4)
    so3 = uniform_rotation(rng)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    voxel = rng.uniform(*s.voxel_range)
    keep = rng.uniform(*s.keep_range)
    noise = rng.uniform(0.0, s.noise_max) if s.noise_max > 0 else 0.0
    seed = int(rng.integers(2**31))
    if u[0] < s.so3:
        rot = so3
    elif u[1] < s.gravity:
        rot = axis_rotation(s.gravity_axis, angle)
    else:
        rot = np.eye(3)
    return Augmentation(rot, float(voxel) if u[2] < s.voxel else 0.0, float(keep) if u[3] < s.keep else 1.0,
                        float(noise), seed)


def augment_fragment(points: np.ndarray, normals: np.ndarray | None, keypoints: np.ndarray,
                     aug: Augmentation) -> tuple[PointCloud, np.ndarray]:
    """The augmented cloud and the keypoints' (K,) indices in it.

    Order: rotation (points and normals), noise, then subsampling (keypoints always kept) or
    voxel downsampling (the keypoints are added back as points of the cloud; normals are then
    dropped, to be estimated, as for a user's downsampled scan). ``points`` (N, 3), ``normals``
    (N, 3) or None, ``keypoints`` (K,) indices."""
    kp = np.asarray(keypoints, dtype=np.int64)
    rot = aug.rotation.astype(np.float32)
    pts = np.asarray(points, dtype=np.float32)
    identity = np.array_equal(aug.rotation, np.eye(3))
    if not identity:
        pts = pts @ rot.T
        normals = None if normals is None else normals @ rot.T
    rng = np.random.default_rng(aug.seed)
    if aug.noise > 0:
        pts = (pts + rng.normal(0.0, aug.noise, pts.shape)).astype(np.float32)
    if aug.voxel > 0:
        sparse = voxel_centroids(pts, aug.voxel)
        return PointCloud(np.concatenate([sparse, pts[kp]])), np.arange(len(sparse), len(sparse) + len(kp))
    if aug.keep < 1.0:
        mask = rng.random(len(pts)) < aug.keep
        mask[kp] = True
        new_index = np.cumsum(mask) - 1
        pts = pts[mask]
        normals = None if normals is None else normals[mask]
        kp = new_index[kp]
    return PointCloud(np.ascontiguousarray(pts), None if normals is None else np.ascontiguousarray(normals)), kp
