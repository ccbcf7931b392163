"""Model configuration.

The configuration travels inside every checkpoint, so a model can be rebuilt from the
checkpoint file alone (``MVDescModel.from_config(ModelConfig.from_dict(d))``).

Defaults are the published MVDesc model trained on 3DMatch (Li et al., CVPR 2020):
8 learned viewpoints, 4 in-plane rotations, L2-Net CNN, soft-view pooling, 32-d output.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

VIEWPOINT_RULES = ("learned", "random", "orbit", "clustered")
FUSIONS = ("soft", "max", "mean", "fuseption", "netvlad")
FRAMES = ("up", "local")  # ModelConfig.frame, DescribeOptions.frame


@dataclass(frozen=True)
class RenderConfig:
    """Renderer settings. Lengths in metres, angles in radians, screen sizes in pixels.

    ``sigma``, ``gamma`` and ``dist_ratio`` only affect the soft (backward) rasterisation.
    """

    num_views: int = 8
    viewpoints: str = "learned"
    image_size: int = 64
    fov_deg: float = 60.0
    znear: float = 0.1
    zfar: float = 6.0
    radius_ratio: float = 0.5
    sigma: float = 1.0 / 64.0
    gamma: float = 5.0
    dist_ratio: float = 3.0
    rho_range: tuple[float, float] = (0.3, 1.0)
    phi_range: tuple[float, float] = (0.0, math.pi / 2.0)
    theta_range: tuple[float, float] = (0.0, 2.0 * math.pi)
    up: tuple[float, float, float] = (0.0, -1.0, 0.0)
    init_seed: int = 0

    def __post_init__(self) -> None:
        if self.viewpoints not in VIEWPOINT_RULES:
            raise ValueError(f"viewpoints must be one of {VIEWPOINT_RULES}, got {self.viewpoints!r}")
        if self.num_views < 1:
            raise ValueError("num_views must be >= 1")
        if self.viewpoints == "clustered" and self.num_views % 3 != 0:
            raise ValueError(
                "clustered (LMVCNN) viewpoints are k directions x 3 distances: num_views must be a "
                f"multiple of 3 (LMVCNN uses 9), got {self.num_views}"
            )
        if self.image_size < 8:
            raise ValueError("image_size must be >= 8")
        if not 0 < self.znear < self.zfar:
            raise ValueError("need 0 < znear < zfar")
        for name in ("rho_range", "phi_range", "theta_range"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name} must be (low, high) with low <= high")


CNN_WIDTHS = (32, 32, 64, 64, 128, 128)  # the published L2-Net's output channels per layer


@dataclass(frozen=True)
class NetConfig:
    """Network settings (doc section 4). ``widths``: the output channels of the CNN's six layers
    (strides 2, 1, 2, 1, 2, 1); the fusion and the embedding take the last one's channels."""

    num_rotations: int = 4
    fusion: str = "soft"
    desc_dim: int = 32
    netvlad_clusters: int = 8
    widths: tuple[int, ...] = CNN_WIDTHS

    def __post_init__(self) -> None:
        if self.fusion not in FUSIONS:
            raise ValueError(f"fusion must be one of {FUSIONS}, got {self.fusion!r}")
        if self.num_rotations not in (1, 2, 4):
            raise ValueError("num_rotations must be 1, 2 or 4 (multiples of 90 degrees)")
        if self.desc_dim < 1:
            raise ValueError("desc_dim must be >= 1")
        widths = tuple(self.widths)
        if len(widths) != len(CNN_WIDTHS) or not all(isinstance(w, int) and not isinstance(w, bool) and w >= 2 for w in widths):
            raise ValueError(f"widths must be {len(CNN_WIDTHS)} channel counts >= 2 (one per CNN layer), got {self.widths!r}")
        object.__setattr__(self, "widths", widths)


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a model. ``default_radius`` and ``dist_factor`` are the
    input scale the model was trained for (3DMatch: 0.025 m and 1; ETH: 0.1 m and 3).
    ``voxel_size`` (metres) is its canonical input sampling (:mod:`mvdesc.ops.sampling`): the
    cloud it draws is the centroids of the user's points per cell of that size; 0 draws the
    cloud as given (the published weights were trained that way, on 6 mm fragments).
    ``frame`` is the keypoint frame it was trained in: ``"up"`` (``render.up`` in the cloud's
    frame, as published) or ``"local"`` (each keypoint's own tangent axis,
    :func:`~mvdesc.ops.frames.tangent_axes` of the drawn points within ``frame_radius`` metres)."""

    render: RenderConfig = field(default_factory=RenderConfig)
    net: NetConfig = field(default_factory=NetConfig)
    default_radius: float = 0.025
    dist_factor: float = 1.0
    voxel_size: float = 0.0
    frame: str = "up"
    frame_radius: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.voxel_size) and self.voxel_size >= 0):
            raise ValueError(f"voxel_size must be a length >= 0 in metres, got {self.voxel_size!r}")
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        if not (math.isfinite(self.frame_radius) and self.frame_radius > 0):
            raise ValueError(f"frame_radius must be a length > 0 in metres, got {self.frame_radius!r}")

    @property
    def total_views(self) -> int:
        """Views seen by the CNN: rendered views x in-plane rotations."""
        return self.render.num_views * self.net.num_rotations

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ModelConfig":
        """Inverse of :meth:`to_dict`. Unknown keys are an error (a newer checkpoint format)."""
        d = dict(d)
        render = _build(RenderConfig, d.pop("render", {}))
        net = _build(NetConfig, d.pop("net", {}))
        top = _build_kwargs(cls, d, skip={"render", "net"})
        return cls(render=render, net=net, **top)


def _build_kwargs(klass: type, d: dict[str, Any], skip: set[str] = frozenset()) -> dict[str, Any]:
    known = {f.name for f in fields(klass)} - set(skip)
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"unknown {klass.__name__} keys: {sorted(unknown)}")
    out = {}
    for k, v in d.items():
        out[k] = tuple(v) if isinstance(v, list) else v
    return out


def _build(klass: type, d: dict[str, Any]):
    return klass(**_build_kwargs(klass, d))
