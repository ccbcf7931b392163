"""Cameras: viewpoint parameters -> model-view-projection matrices -> projected points.

Coordinate conventions (written once; every other module follows them)
----------------------------------------------------------------------
* World frame: the point cloud's own frame, in metres.
* Viewpoint ``k``: spherical coordinates ``(rho_k, phi_k, theta_k)`` in the local reference
  frame (LRF) of a keypoint ``p`` with unit normal ``n``. Eye in the LRF:
  ``e = (rho sin(phi) cos(theta), rho sin(phi) sin(theta), rho cos(phi))``.
* LRF at ``p`` (rows x, y, z): ``z = n/|n|``, ``x = normalize(u x z)`` with ``u = up/|up|``,
  ``y = normalize(z x x)``. Eye in world coordinates: ``p + e_x x + e_y y + e_z z``.
* Degenerate frames: when the normal (or a view direction ``f``) is parallel to ``up`` within
  ``|u x z| < PARALLEL_SIN``, the cross product is rounding noise. Those rows use ``up`` tilted
  by ``UP_TILT`` radians toward the world axis least aligned with it (a fixed, deterministic
  perturbation) instead, so the frame is a smooth function of the normal there; every other row
  is computed exactly as the published formula (bit for bit).
* Look-at camera (OpenGL): ``f = normalize(eye - p)``, ``r = normalize(up x f)``,
  ``v = normalize(f x r)``; world->camera rotation has rows ``[r; v; f]`` and translation
  ``-R eye``. The camera looks along ``-f``; ``p`` lies at negative camera z.
* Projection: OpenGL perspective (vertical fov, aspect 1, near, far).
* "NDC" in this package means the OpenGL normalised device coordinates mapped to ``[0, 1]``:
  ``ndc = (clip_xyz / clip_w + 1) / 2``. A point is inside the frustum when all three lie in
  ``[0, 1]``. ``ndc_z`` is the (non-linear) z-buffer key; ``depth`` is the linear camera
  depth in metres.
* Screen: pixel ``(px, py)``, ``0 <= px, py <= S-1``, has its centre at
  ``(px/(S-1), py/(S-1))`` in NDC units and is stored at image row ``S-1-py``, column ``px``
  (``py = 0`` is the bottom row).
* Point discs: world radius ``r_w`` (already multiplied by the radius ratio) becomes the
  screen radius ``r_s = r_w / (tan(fov/2) * depth)`` in NDC units (twice the geometric
  projection; kept as the published model was trained with it).

Shapes: ``B`` keypoints, ``V`` views, ``N`` cloud points, ``M = B*V`` images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from .constants import PARALLEL_SIN, RADIUS_EPS, UP_TILT, W_EPS  # noqa: F401  (re-exported)


def perspective_matrix(fov_deg: float, znear: float, zfar: float, aspect: float = 1.0) -> torch.Tensor:
    """OpenGL perspective projection, (4, 4) float32. Computed in float64, then rounded."""
    t = math.tan(math.radians(fov_deg) / 2.0)
    m = torch.zeros(4, 4, dtype=torch.float64)
    m[0, 0] = 1.0 / aspect / t
    m[1, 1] = 1.0 / t
    m[2, 2] = -(zfar + znear) / (zfar - znear)
    m[2, 3] = -2.0 * zfar * znear / (zfar - znear)
    m[3, 2] = -1.0
    return m.to(torch.float32)


def spherical_to_local(rho: torch.Tensor, phi: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """Eye positions in the keypoint's LRF. ``rho, phi, theta``: (V,) -> (V, 3) metres."""
    return torch.stack(
        (rho * torch.sin(phi) * torch.cos(theta), rho * torch.sin(phi) * torch.sin(theta), rho * torch.cos(phi)),
        dim=1,
    )


def tilted_up(up: torch.Tensor) -> torch.Tensor:
    """``up`` (3,) -> the unit vector ``UP_TILT`` radians from it, toward the world axis least
    aligned with it (ties: the lowest axis index). Deterministic; differentiable in ``up``."""
    return tilted_ups(up.view(1, 3))[0]


def tilted_ups(ups: torch.Tensor) -> torch.Tensor:
    """:func:`tilted_up` of each row of ``ups`` (B, 3) -> (B, 3)."""
    u = F.normalize(ups, dim=-1)
    axis = F.one_hot(u.detach().abs().argmin(dim=-1), 3).to(u.dtype)
    a = F.normalize(axis - (axis * u).sum(-1, keepdim=True) * u, dim=-1)
    return math.cos(UP_TILT) * u + math.sin(UP_TILT) * a


def safe_up(up: torch.Tensor, directions: torch.Tensor) -> torch.Tensor:
    """The up vector to cross with each unit direction: ``up`` itself (unchanged, broadcast to
    ``directions``' shape) unless the direction is parallel to it (``|u x d| < PARALLEL_SIN``,
    either sign), then :func:`tilted_up`. ``up``: (3,), or one per keypoint (B, 3) with
    ``directions`` (B, 3) or (B, V, 3); ``directions``: (..., 3) unit."""
    if up.dim() == 2:
        return _safe_ups(up, directions)
    u = F.normalize(up.view(3), dim=0).expand_as(directions)
    parallel = torch.linalg.vector_norm(torch.cross(u, directions, dim=-1), dim=-1, keepdim=True) < PARALLEL_SIN
    plain = up.view(3).expand_as(directions)
    if not bool(parallel.any()):
        return plain
    return torch.where(parallel, tilted_up(up).to(directions.dtype).expand_as(directions), plain)


def _safe_ups(ups: torch.Tensor, directions: torch.Tensor) -> torch.Tensor:
    """:func:`safe_up` with one up vector per keypoint, ``ups`` (B, 3)."""
    shape = (ups.shape[0],) + (1,) * (directions.dim() - 2) + (3,)
    plain = ups.reshape(shape).expand_as(directions)
    u = F.normalize(ups, dim=-1).reshape(shape).expand_as(directions)
    parallel = torch.linalg.vector_norm(torch.cross(u, directions, dim=-1), dim=-1, keepdim=True) < PARALLEL_SIN
    if not bool(parallel.any()):
        return plain
    return torch.where(parallel, tilted_ups(ups).to(directions.dtype).reshape(shape).expand_as(directions), plain)


def local_frames(normals: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
    """LRF axes per keypoint. ``normals``: (B, 3), ``up``: (3,) or (B, 3) -> (B, 3, 3), rows x, y, z.
    A normal parallel to ``up`` gets the tilted up (module docstring)."""
    z = F.normalize(normals, dim=1)
    u = F.normalize(safe_up(up, z), dim=1)
    x = F.normalize(torch.cross(u, z, dim=1), dim=1)
    y = F.normalize(torch.cross(z, x, dim=1), dim=1)
    return torch.stack((x, y, z), dim=1)


def look_at(eye: torch.Tensor, center: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
    """World->camera matrices. ``eye``: (B, V, 3), ``center``: (B, 3), ``up``: (3,) or (B, 3) -> (B, V, 4, 4)."""
    front = F.normalize(eye - center[:, None, :], dim=2)
    up_b = safe_up(up, front)
    right = F.normalize(torch.cross(up_b, front, dim=2), dim=2)
    upv = F.normalize(torch.cross(front, right, dim=2), dim=2)
    rot = torch.stack((right, upv, front), dim=2)  # (B, V, 3, 3) rows r, v, f
    trans = -torch.matmul(rot, eye[..., None])  # (B, V, 3, 1)
    top = torch.cat((rot, trans), dim=3)
    bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=eye.dtype, device=eye.device).expand(*eye.shape[:2], 1, 4)
    return torch.cat((top, bottom), dim=2)


def camera_matrices(
    centers: torch.Tensor,
    normals: torch.Tensor,
    eye_local: torch.Tensor,
    up: torch.Tensor,
    proj: torch.Tensor,
) -> torch.Tensor:
    """Model-view-projection matrices for every (keypoint, view).

    ``centers``, ``normals``: (B, 3); ``eye_local``: (V, 3) eye positions in the LRF (metres,
    already scaled by any distance factor); ``up``: (3,), or (B, 3) for a frame per keypoint
    (:func:`~mvdesc.ops.frames.tangent_axes`); ``proj``: (4, 4) -> (B, V, 4, 4).
    """
    axes = local_frames(normals, up)  # (B, 3, 3)
    eye = torch.matmul(eye_local.view(1, -1, 1, 3), axes.view(-1, 1, 3, 3)).squeeze(2) + centers[:, None, :]
    view = look_at(eye, centers, up)
    return torch.matmul(proj.to(view.dtype).view(1, 1, 4, 4), view)


@dataclass
class ProjectedPoints:
    """Cloud points projected into ``M`` images; every field is (M, N).

    ``x, y, z``: NDC in [0, 1] (``z`` is the z-buffer key); ``depth``: linear camera depth in
    metres; ``radius``: disc radius in NDC units; ``valid``: inside the frustum with a
    usable disc. Values where ``valid`` is False are unspecified.
    """

    x: torch.Tensor
    y: torch.Tensor
    z: torch.Tensor
    depth: torch.Tensor
    radius: torch.Tensor
    valid: torch.Tensor

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.x.shape)  # type: ignore[return-value]


def _const(value: float, like: torch.Tensor) -> torch.Tensor:
    return torch.tensor(value, dtype=like.dtype, device=like.device)


def ndc_to_depth(z: torch.Tensor, znear: float, zfar: float) -> torch.Tensor:
    """Linear camera depth (metres) from the [0, 1] NDC z:
    ``2 n f / ((f + n) - (2 z - 1)(f - n))``, every constant rounded to ``z``'s dtype first."""
    one = _const(1.0, z)
    return _const(2.0 * znear * zfar, z) / (_const(zfar + znear, z) - (_const(2.0, z) * z - one) * _const(zfar - znear, z))


def project_points(
    points: torch.Tensor,
    radii: torch.Tensor,
    mvp: torch.Tensor,
    znear: float,
    zfar: float,
    tan_half_fov: float,
) -> ProjectedPoints:
    """Project a cloud into ``M`` cameras.

    ``points``: (N, 3) metres; ``radii``: (N,) world disc radii in metres (radius ratio
    applied); ``mvp``: (M, 4, 4). Differentiable in ``mvp`` and ``points``.

    The arithmetic is written out element by element, in the input dtype and in a fixed order
    (``clip_r = ((m_r0 x + m_r1 y) + m_r2 z) + m_r3``, constants rounded to the dtype first), so
    that the compiled CPU renderer, which does the same operations, produces the same bits.
    """
    xyz = points.to(mvp.dtype)
    px, py, pz = xyz[:, 0], xyz[:, 1], xyz[:, 2]

    def clip_row(r: int) -> torch.Tensor:
        m = mvp[:, r, :, None]  # (M, 4, 1)
        return ((m[:, 0] * px + m[:, 1] * py) + m[:, 2] * pz) + m[:, 3]

    cx, cy, cz, cw = (clip_row(r) for r in range(4))
    zero, one, half = _const(0.0, cw), _const(1.0, cw), _const(0.5, cw)
    w_ok = cw.abs() >= _const(W_EPS, cw)
    safe_w = torch.where(w_ok, cw, one)
    x = (cx / safe_w + one) * half
    y = (cy / safe_w + one) * half
    z = (cz / safe_w + one) * half
    rad = radii.to(mvp.dtype)
    valid = (
        w_ok
        & (x >= zero) & (x <= one)
        & (y >= zero) & (y <= one)
        & (z >= zero) & (z <= one)
        & (rad >= _const(RADIUS_EPS, rad))[None, :]
    )
    # Invalid entries get a harmless depth so that no inf/NaN reaches autograd.
    depth = ndc_to_depth(torch.where(valid, z, half), znear, zfar)
    radius = rad[None, :] / (_const(tan_half_fov, depth) * depth)
    return ProjectedPoints(x=x, y=y, z=z, depth=depth, radius=radius, valid=valid)
