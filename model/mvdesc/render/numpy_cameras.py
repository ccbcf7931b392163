"""The cameras of :mod:`mvdesc.render.cameras` in numpy, operation by operation (no torch).

The torch-free inference path (:mod:`mvdesc.inference`'s default on CPU) builds its
model-view-projection matrices here; training builds them with the torch functions, which carry
the viewpoints' gradient. Both must give the same bits, so that a model is used on exactly the
views it was trained on and the two paths' descriptors are equal. Every function mirrors its
torch namesake's arithmetic in float32, in torch's order:

* products of small matrices accumulate one term after the other from zero (torch's kernel for
  small batched matrix products);
* a vector's length is ``sqrt(fma(z, z, fma(y, y, x * x)))`` and a cross product's component
  ``fma(a, b, -(c * d))`` (torch's vectorised kernels contract them into fused multiply-adds);
  numpy has no fused multiply-add, so :func:`_fma` forms it in float64, where the float32
  products are exact, and rounds once more (a double rounding: it can differ from the fused
  result only when the float64 sum falls exactly half-way between two float32 values);
* the viewpoints' sines and cosines are inputs: torch's float32 ``sin``/``cos`` are not numpy's,
  so they are computed once with torch and kept (:mod:`mvdesc.model_file`).

``tests/render/test_numpy_cameras.py`` holds them to the torch functions bit for bit, the
degenerate frames (a normal or view direction along ``up``) included.
Shapes: ``B`` keypoints, ``V`` views. Positions in metres.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import PARALLEL_SIN, UP_TILT

F32 = np.float32
_EPS = F32(1e-12)  # F.normalize's eps
_ZERO = F32(0.0)


def _fma(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``a * b + c`` for float32 arrays, rounded to float32 once from float64 (the product of two
    float32 values is exact in float64)."""
    return (a.astype(np.float64) * b.astype(np.float64) + c.astype(np.float64)).astype(F32)


def vector_norm(x: np.ndarray) -> np.ndarray:
    """``torch.linalg.vector_norm(x, dim=-1)`` of (..., 3) float32 -> (...)."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(_fma(x2, x2, _fma(x1, x1, x0 * x0)))


def normalize(x: np.ndarray) -> np.ndarray:
    """``F.normalize(x, dim=-1)`` of (..., 3) float32."""
    return x / np.maximum(vector_norm(x), _EPS)[..., None]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``torch.cross(a, b, dim=-1)`` of (..., 3) float32 arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((_fma(a1, b2, -(a2 * b1)), _fma(a2, b0, -(a0 * b2)), _fma(a0, b1, -(a1 * b0))), axis=-1)


def eye_positions(rho: np.ndarray, sin_phi: np.ndarray, cos_phi: np.ndarray, sin_theta: np.ndarray,
                  cos_theta: np.ndarray, dist_factor: float = 1.0) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.spherical_to_local` of the clamped viewpoints, distances
    scaled by ``dist_factor`` (as ``MultiViewRenderer.camera_matrices`` does): (V,) each -> (V, 3)."""
    r = rho.astype(F32) * F32(dist_factor)
    return np.stack(((r * sin_phi) * cos_theta, (r * sin_phi) * sin_theta, r * cos_phi), axis=1)


def tilted_ups(ups: np.ndarray) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.tilted_ups`: (B, 3) -> (B, 3)."""
    u = normalize(ups)
    axis = np.zeros_like(u)
    axis[np.arange(len(u)), np.abs(u).argmin(axis=-1)] = 1.0
    dot = (axis[:, 0] * u[:, 0] + axis[:, 1] * u[:, 1]) + axis[:, 2] * u[:, 2]
    a = normalize(axis - dot[:, None] * u)
    return F32(math.cos(UP_TILT)) * u + F32(math.sin(UP_TILT)) * a


def safe_up(up: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.safe_up`: ``up`` (3,) or (B, 3), ``directions`` (B, 3) or
    (B, V, 3) unit -> the up vector to cross with each direction, ``directions``' shape."""
    if up.ndim == 2:
        shape = (up.shape[0],) + (1,) * (directions.ndim - 2) + (3,)
        plain = np.broadcast_to(up.reshape(shape), directions.shape)
        u = np.broadcast_to(normalize(up).reshape(shape), directions.shape)
        tilted = lambda: np.broadcast_to(tilted_ups(up).reshape(shape), directions.shape)  # noqa: E731
    else:
        plain = np.broadcast_to(up.reshape(3), directions.shape)
        u = np.broadcast_to(normalize(up.reshape(3)), directions.shape)
        tilted = lambda: np.broadcast_to(tilted_ups(up.reshape(1, 3))[0], directions.shape)  # noqa: E731
    parallel = vector_norm(cross(u, directions))[..., None] < F32(PARALLEL_SIN)
    if not parallel.any():
        return plain
    return np.where(parallel, tilted(), plain)


def local_frames(normals: np.ndarray, up: np.ndarray) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.local_frames`: (B, 3), up (3,) or (B, 3) -> (B, 3, 3), rows x, y, z."""
    z = normalize(normals)
    u = normalize(safe_up(up, z))
    x = normalize(cross(u, z))
    y = normalize(cross(z, x))
    return np.stack((x, y, z), axis=1)


def _matvec_rows(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``sum_k m[..., i, k] v[..., k]`` accumulated from zero, term after term: (..., R, C), (..., C) -> (..., R)."""
    acc = _ZERO + m[..., :, 0] * v[..., None, 0]
    for k in range(1, m.shape[-1]):
        acc = acc + m[..., :, k] * v[..., None, k]
    return acc


def look_at(eye: np.ndarray, center: np.ndarray, up: np.ndarray) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.look_at`: ``eye`` (B, V, 3), ``center`` (B, 3), ``up`` (3,) or (B, 3) -> (B, V, 4, 4)."""
    front = normalize(eye - center[:, None, :])
    up_b = safe_up(up, front)
    right = normalize(cross(up_b, front))
    upv = normalize(cross(front, right))
    rot = np.stack((right, upv, front), axis=2)  # (B, V, 3, 3) rows r, v, f
    trans = -_matvec_rows(rot, eye)
    out = np.zeros(eye.shape[:2] + (4, 4), dtype=F32)
    out[..., :3, :3] = rot
    out[..., :3, 3] = trans
    out[..., 3, 3] = 1.0
    return out


def camera_matrices(centers: np.ndarray, normals: np.ndarray, eye_local: np.ndarray, up: np.ndarray,
                    proj: np.ndarray) -> np.ndarray:
    """:func:`~mvdesc.render.cameras.camera_matrices` in float32: ``centers``, ``normals`` (B, 3);
    ``eye_local`` (V, 3) (:func:`eye_positions`); ``up`` (3,) or (B, 3); ``proj`` (4, 4) -> (B, V, 4, 4)."""
    centers = np.asarray(centers, dtype=F32)
    axes = local_frames(np.asarray(normals, dtype=F32), np.asarray(up, dtype=F32))  # (B, 3, 3)
    el = np.asarray(eye_local, dtype=F32)
    # eye[b, v, j] = sum_k el[v, k] axes[b, k, j]
    acc = _ZERO + el[None, :, 0, None] * axes[:, None, 0, :]
    for k in (1, 2):
        acc = acc + el[None, :, k, None] * axes[:, None, k, :]
    eye = acc + centers[:, None, :]
    view = look_at(eye, centers, np.asarray(up, dtype=F32))
    p = np.asarray(proj, dtype=F32)
    # mvp[b, v, i, j] = sum_k p[i, k] view[b, v, k, j]
    mvp = _ZERO + p[:, 0, None] * view[..., 0, None, :]
    for k in (1, 2, 3):
        mvp = mvp + p[:, k, None] * view[..., k, None, :]
    return mvp
