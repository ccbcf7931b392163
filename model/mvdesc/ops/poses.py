"""Camera poses and intrinsics: their checks, and the 3DMatch fusion tool's float32 pose
arithmetic (so that fused fragments match the benchmark's to the bit). Pure functions of
arrays; poses are (4, 4) camera-to-world (or -to-base) matrices, metres."""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def check_pose(pose, what: str) -> np.ndarray:
    """A finite rigid 4x4 (orthonormal rotation with det +1, last row 0 0 0 1, to 1e-3) or
    ``InputError``. Returns it as float64."""
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape != (4, 4):
        raise InputError("pose_bad_shape", f"{what}: a pose must be a 4x4 matrix, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError("pose_nonfinite", f"{what}: the pose has NaN or infinite entries")
    rot = arr[:3, :3]
    if (np.abs(arr[3] - [0, 0, 0, 1]).max() > 1e-6 or np.abs(rot.T @ rot - np.eye(3)).max() > 1e-3
            or abs(np.linalg.det(rot) - 1) > 1e-3):
        raise InputError("pose_not_rigid", f"{what}: the pose is not a rigid transform (rotation not orthonormal "
                         "with det +1, or last row not 0 0 0 1)")
    return arr


# The tool's float32 4x4 inverse (cofactor expansion): for each entry of the inverse, six signed
# triple products summed left to right. Entry order and term order follow the tool so the rounding
# is the same; ``(sign, a, b, c)`` means ``sign * m[a] * m[b] * m[c]`` (row-major indices).
_COFACTOR_TERMS = {
    0: "+5,10,15 -5,11,14 -9,6,15 +9,7,14 +13,6,11 -13,7,10",
    4: "-4,10,15 +4,11,14 +8,6,15 -8,7,14 -12,6,11 +12,7,10",
    8: "+4,9,15 -4,11,13 -8,5,15 +8,7,13 +12,5,11 -12,7,9",
    12: "-4,9,14 +4,10,13 +8,5,14 -8,6,13 -12,5,10 +12,6,9",
    1: "-1,10,15 +1,11,14 +9,2,15 -9,3,14 -13,2,11 +13,3,10",
    5: "+0,10,15 -0,11,14 -8,2,15 +8,3,14 +12,2,11 -12,3,10",
    9: "-0,9,15 +0,11,13 +8,1,15 -8,3,13 -12,1,11 +12,3,9",
    13: "+0,9,14 -0,10,13 -8,1,14 +8,2,13 +12,1,10 -12,2,9",
    2: "+1,6,15 -1,7,14 -5,2,15 +5,3,14 +13,2,7 -13,3,6",
    6: "-0,6,15 +0,7,14 +4,2,15 -4,3,14 -12,2,7 +12,3,6",
    10: "+0,5,15 -0,7,13 -4,1,15 +4,3,13 +12,1,7 -12,3,5",
    14: "-0,5,14 +0,6,13 +4,1,14 -4,2,13 -12,1,6 +12,2,5",
    3: "-1,6,11 +1,7,10 +5,2,11 -5,3,10 -9,2,7 +9,3,6",
    7: "+0,6,11 -0,7,10 -4,2,11 +4,3,10 +8,2,7 -8,3,6",
    11: "-0,5,11 +0,7,9 +4,1,11 -4,3,9 -8,1,7 +8,3,5",
    15: "+0,5,10 -0,6,9 -4,1,10 +4,2,9 +8,1,6 -8,2,5",
}


def inverse_f32(m: np.ndarray) -> np.ndarray:
    """(..., 16) float32 row-major 4x4 -> its inverse, in the tool's float32 arithmetic."""
    inv = np.empty_like(m)
    for entry, terms in _COFACTOR_TERMS.items():
        acc = None
        for term in terms.split():
            a, b, c = (int(t) for t in term[1:].split(","))
            prod = (m[..., a] * m[..., b]) * m[..., c]
            if acc is None:
                acc = prod if term[0] == "+" else -prod
            else:
                acc = acc + prod if term[0] == "+" else acc - prod
        inv[..., entry] = acc
    det = ((m[..., 0] * inv[..., 0] + m[..., 1] * inv[..., 4]) + m[..., 2] * inv[..., 8]) + m[..., 3] * inv[..., 12]
    scale = (1.0 / det.astype(np.float64)).astype(np.float32)
    return inv * scale[..., None]


def relative_poses(cam2world, base: int = 0) -> np.ndarray:
    """``cam2base = inv(cam2world[base]) @ cam2world[f]`` for (F, 4, 4) camera-to-world poses, as
    the benchmark's tool computes it: float32 throughout (its cofactor inverse, products summed
    left to right). Returns (F, 4, 4) float64 holding those float32 values."""
    w = np.asarray(cam2world, dtype=np.float64).astype(np.float32).reshape(-1, 4, 4)
    b = inverse_f32(w[base].reshape(16)).reshape(4, 4)
    out = np.empty_like(w)
    for i in range(4):
        for j in range(4):
            acc = b[i, 0] * w[:, 0, j]
            for k in range(1, 4):
                acc = acc + b[i, k] * w[:, k, j]
            out[:, i, j] = acc
    return out.astype(np.float64)


def check_intrinsics(intrinsics) -> np.ndarray:
    """A finite (3, 3) pinhole K with fx, fy > 0 (pixels) or ``InputError``; as float64."""
    k = np.asarray(intrinsics, dtype=np.float64)
    if k.shape != (3, 3) or not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise InputError("intrinsics_invalid", f"intrinsics must be a finite 3x3 K with fx, fy > 0, got {k.tolist()}")
    return k
