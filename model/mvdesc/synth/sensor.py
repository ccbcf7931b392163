"""A simulated Kinect-like structured-light depth camera, ray cast with Open3D.

Camera frame: OpenCV (x right, y down, z forward), metres. Pixel (u, v) looks along
``((u - cx) / fx, (v - cy) / fy, 1)``; a depth image holds z (not the range along the ray).

Noise model (Kinect v1), applied in this order to the true depth z of every hit:

1. Range limit: hits with z < ``min_depth`` (0.4 m) or z > ``max_depth`` (5.0 m) read 0.
2. Dropout at grazing angles: with theta the angle between the ray and the surface normal, a
   pixel reads 0 with probability ``clip((theta - 70 deg) / (88 deg - 70 deg), 0, 1)``.
3. Dropout at depth edges: pixels within 1 px of a depth discontinuity (a 4-neighbour whose
   true depth differs by more than ``edge_jump`` = 4 % of z) read 0 with probability 0.7;
   pixels the IR projector (``baseline`` = 0.075 m to the camera's +x) cannot see read 0
   (the structured-light shadow beside foreground objects, found along the image rows, which
   are the epipolar lines: ``projector_shadow``).
4. Random speckle dropout with probability 0.002.
5. Axial noise: ``z += N(0, sigma(z, theta))`` with (Nguyen, Izadi & Lovell 2012, Kinect v1)
   ``sigma = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2``
   (metres, theta in radians; frontal: 1.2 mm at 0.4 m, 6.1 mm at 2 m, 14 mm at 3 m, 23 mm at 3.8 m).
6. Disparity quantisation: disparity ``D = fx * baseline / z`` (pixels) is rounded to 1/8 px,
   ``z = fx * baseline / round(8 D) * 8``, so depth steps are ``z^2 / (8 fx b)``: 1.1 cm at 2 m,
   2.6 cm at 3 m (fx = 585, b = 0.075).
7. Millimetre rounding, as the 16-bit depth PNGs store it.

Everything random draws from the ``numpy.random.Generator`` passed in, so a seed reproduces it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class DepthCamera:
    """Intrinsics (pixels) and the noise parameters documented in the module docstring."""

    width: int = 640
    height: int = 480
    fx: float = 585.0
    fy: float = 585.0
    cx: float = 320.0
    cy: float = 240.0
    min_depth: float = 0.4
    max_depth: float = 5.0
    baseline: float = 0.075
    disparity_step: float = 1.0 / 8.0
    sigma_base: float = 0.0012
    sigma_quad: float = 0.0019
    sigma_angle: float = 0.0001
    grazing_start_deg: float = 70.0
    grazing_end_deg: float = 88.0
    edge_jump: float = 0.04
    edge_drop: float = 0.7
    speckle_drop: float = 0.002
    noise: bool = True
    quantise: bool = True
    shadows: bool = True

    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) float64 K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def scaled(self, factor: float) -> "DepthCamera":
        """The same camera at ``factor`` times the resolution (small images for tests)."""
        from dataclasses import replace

        return replace(self, width=int(round(self.width * factor)), height=int(round(self.height * factor)),
                       fx=self.fx * factor, fy=self.fy * factor, cx=self.cx * factor, cy=self.cy * factor)

    def ideal(self) -> "DepthCamera":
        """No noise, no quantisation, no dropout (the range limit stays)."""
        from dataclasses import replace

        return replace(self, noise=False, quantise=False, shadows=False, edge_drop=0.0, speckle_drop=0.0,
                       grazing_start_deg=90.0, grazing_end_deg=91.0)

    def sigma(self, z: np.ndarray, theta: np.ndarray | float = 0.0) -> np.ndarray:
        """Axial noise standard deviation (metres) at depth z (metres), incidence angle theta (rad)."""
        z = np.asarray(z, dtype=np.float64)
        theta = np.minimum(np.asarray(theta, dtype=np.float64), np.deg2rad(89.0))
        return (self.sigma_base + self.sigma_quad * (z - 0.4) ** 2
                + self.sigma_angle / np.sqrt(np.maximum(z, 1e-3)) * theta ** 2 / (np.pi / 2 - theta) ** 2)

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) float64 camera-frame directions with z = 1 (pixel centres at integer u, v)."""
        return _directions(self.width, self.height, self.fx, self.fy, self.cx, self.cy)[0]


@lru_cache(maxsize=8)
def _directions(width, height, fx, fy, cx, cy) -> tuple[np.ndarray, np.ndarray]:
    """Read-only (H, W, 3) ray directions (z = 1) and (H, W) their lengths, float64."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
    n = np.linalg.norm(d, axis=-1)
    d.flags.writeable = False
    n.flags.writeable = False
    return d, n


def _cast(scene, origins: np.ndarray, dirs: np.ndarray):
    from .._open3d import open3d

    o3d = open3d()

    rays = np.concatenate([np.broadcast_to(origins, dirs.shape), dirs], axis=-1).astype(np.float32)
    out = scene.cast_rays(o3d.core.Tensor(rays))
    return out["t_hit"].numpy(), out["primitive_normals"].numpy()


def _edges(z: np.ndarray, valid: np.ndarray, jump_rel: float) -> np.ndarray:
    """(H, W) bool: pixels beside a depth discontinuity (a 4-neighbour differs by more than
    ``jump_rel`` of the nearer depth, or only one of the two has a reading)."""
    zz = np.where(valid, z, np.inf)
    edge = np.zeros(z.shape, dtype=bool)
    for a, b, sa, sb in ((zz[1:], zz[:-1], np.s_[1:], np.s_[:-1]),
                         (zz[:, 1:], zz[:, :-1], np.s_[:, 1:], np.s_[:, :-1])):
        with np.errstate(invalid="ignore"):
            jump = (np.abs(a - b) > jump_rel * np.minimum(a, b)) | (np.isinf(a) != np.isinf(b))
        edge[sa] |= jump
        edge[sb] |= jump
    return edge


def projector_shadow(z: np.ndarray, valid: np.ndarray, camera: DepthCamera) -> np.ndarray:
    """(H, W) bool: pixels the IR projector (``baseline`` along the camera's +x) cannot light.

    Rows are epipolar lines: a point at column u lands on projector column ``u - fx b / z``; it is
    in shadow when a pixel to its right (nearer the projector) lands at or left of that column,
    i.e. a nearer surface blocks the projector's ray (a scan of running minima per row)."""
    u = np.arange(z.shape[1], dtype=np.float32)
    col = np.where(valid, u - camera.fx * camera.baseline / np.maximum(z, 1e-6), np.inf).astype(np.float32)
    right_min = np.minimum.accumulate(col[:, ::-1], axis=1)[:, ::-1]
    blocked = np.empty_like(valid)
    blocked[:, :-1] = right_min[:, 1:] < col[:, :-1] - 0.5
    blocked[:, -1] = False
    return blocked & valid


def render_depth(scene, cam2world: np.ndarray, camera: DepthCamera, rng: np.random.Generator | None = None) -> np.ndarray:
    """Simulated depth image (H, W) float32 metres (0 = no reading) of an
    ``open3d.t.geometry.RaycastingScene`` seen from the (4, 4) camera-to-world pose."""
    cam2world = np.asarray(cam2world, dtype=np.float64)
    r, t = cam2world[:3, :3], cam2world[:3, 3]
    d_cam, length = _directions(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
    d_world = (d_cam @ r.T).astype(np.float32)
    t_hit, normals = _cast(scene, t, d_world)
    valid = np.isfinite(t_hit) & (t_hit >= camera.min_depth) & (t_hit <= camera.max_depth)
    z = np.where(valid, t_hit, 0.0).astype(np.float64)  # directions have z_cam = 1: t is the depth
    cos = np.abs(np.einsum("hwc,hwc->hw", d_world, normals)) / length
    theta = np.arccos(np.clip(cos, 0.0, 1.0))
    if rng is None:
        rng = np.random.default_rng(0)
    keep = valid.copy()
    g0, g1 = np.deg2rad(camera.grazing_start_deg), np.deg2rad(camera.grazing_end_deg)
    keep &= rng.random(z.shape, dtype=np.float32) >= np.clip((theta - g0) / (g1 - g0), 0.0, 1.0)
    if camera.edge_drop > 0:
        edge = _edges(z, valid, camera.edge_jump)
        keep &= ~(edge & (rng.random(z.shape, dtype=np.float32) < camera.edge_drop))
    if camera.shadows:
        keep &= ~projector_shadow(z, valid, camera)
    if camera.speckle_drop > 0:
        keep &= rng.random(z.shape, dtype=np.float32) >= camera.speckle_drop
    if camera.noise:
        z = z + rng.standard_normal(z.shape, dtype=np.float32) * camera.sigma(np.where(keep, z, 1.0), theta)
    if camera.quantise:
        fb = camera.fx * camera.baseline
        disp = np.round(fb / np.maximum(z, 1e-6) / camera.disparity_step) * camera.disparity_step
        z = np.where(disp > 0, fb / np.maximum(disp, 1e-9), 0.0)
    z = np.round(z * 1000.0) / 1000.0
    keep &= (z >= camera.min_depth) & (z <= camera.max_depth)
    return np.where(keep, z, 0.0).astype(np.float32)
