"""What :func:`~mvdesc.inference.describe` is asked to do and what it reports: its options
(checked once, on construction), the parsers of the values users write for them, its per-stage
timings and the error its deadline raises."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..config import FRAMES, ModelConfig
from ..engines import ENGINES, PRECISIONS
from ..errors import InputError
from ..ops.normals import DEFAULT_KNN
from ..render.zbuffer import BACKENDS

DEFAULT_BATCH = 32


class DeadlineExceeded(TimeoutError):
    """``describe`` passed its ``deadline`` (checked between batches)."""


def _bad(message: str) -> None:
    raise InputError("bad_parameter", message)


def parse_radius(text: str | None, name: str = "radius") -> float | str | None:
    """The point radius as a user writes it (CLI flag or form field): None (the model's),
    ``"per-point"``, or a positive number of metres. ``InputError`` ``bad_parameter`` else."""
    if text is None or text == "per-point":
        return text
    try:
        r = float(text)
    except (TypeError, ValueError):
        r = float("nan")
    if not (math.isfinite(r) and r > 0):
        _bad(f"{name} must be a positive number of metres or 'per-point', got {text!r}")
    return r


def parse_origin(text: str | None, name: str = "sensor_origin") -> tuple[float, float, float]:
    """A point in metres as a user writes it: ``"x,y,z"`` or a JSON array ``"[x, y, z]"`` of
    three finite numbers; None is the origin. ``InputError`` ``bad_parameter`` else."""
    if text is None:
        return (0.0, 0.0, 0.0)
    body = text.strip()
    if body.startswith("[") and body.endswith("]"):
        body = body[1:-1]
    try:
        xyz = tuple(float(v) for v in body.split(","))
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(math.isfinite(c) for c in xyz):
        _bad(f"{name} must be three finite numbers in metres, 'x,y,z' or [x, y, z], got {text!r}")
    return xyz  # type: ignore[return-value]


@dataclass(frozen=True)
class DescribeOptions:
    """How :func:`describe` turns a cloud into descriptors; checked once, on construction
    (``InputError`` ``bad_parameter``). The same object travels from the CLI, the service, the
    evaluation and training's validation into :func:`describe`.

    Input scale (None: the model's own, from its checkpoint):
      ``radius``: point radius in metres, or ``"per-point"``;
      ``dist_factor``: viewpoint distance multiplier (1 indoors, 3 for outdoor scans);
      ``voxel_size``: canonical input sampling in metres (:mod:`mvdesc.ops.sampling`; 0: none).
    Normals (clouds without their own): ``knn`` neighbours, facing ``sensor_origin`` (metres).
    Keypoint frame (None: the one the model was trained in, ``ModelConfig.frame`` /
      ``frame_radius``): ``frame`` ``"up"`` (the checkpoint's up vector in the cloud's frame: for
      upright scans) or ``"local"`` (each keypoint's own tangent axis,
      :func:`~mvdesc.ops.frames.tangent_axes` of the drawn points within ``frame_radius`` metres:
      the same descriptor however the cloud is turned, for scans that are not upright).
    Execution: ``batch_size`` keypoints per network call; ``device`` ``cpu``/``cuda``;
      ``engine`` ``auto``/``torch``/``openvino`` and ``precision`` ``auto``/``fp32``/``bf16``
      (:mod:`mvdesc.engines`); ``backend`` the rasteriser (``auto``, see
      :func:`~mvdesc.render.zbuffer.resolve_backend`).
    ``exact``: the reference path -- no sampling, normals of the whole cloud, whole-cloud
      rendering, torch fp32, one batch after the other; engine, precision and voxel_size must
      then be left unset.
    """

    radius: float | str | None = None
    dist_factor: float | None = None
    voxel_size: float | None = None
    knn: int = DEFAULT_KNN
    sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    batch_size: int = DEFAULT_BATCH
    device: str = "cpu"
    engine: str = "auto"
    precision: str = "auto"
    backend: str = "auto"
    exact: bool = False
    frame: str | None = None
    frame_radius: float | None = None

    def __post_init__(self) -> None:
        r = self.radius
        if isinstance(r, str):
            if r != "per-point":
                _bad(f"radius must be a number of metres or 'per-point', got {r!r}")
        elif r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            _bad(f"radius must be a positive number of metres, got {r!r}")
        df = self.dist_factor
        if df is not None and not (isinstance(df, (int, float)) and math.isfinite(df) and df > 0):
            _bad(f"dist_factor must be a positive number, got {df!r}")
        v = self.voxel_size
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            _bad(f"voxel_size must be a length >= 0 in metres, got {v!r}")
        if not isinstance(self.knn, int) or isinstance(self.knn, bool) or self.knn < 3:
            _bad(f"knn must be an integer of at least 3, got {self.knn!r}")
        try:
            origin = tuple(float(c) for c in self.sensor_origin)
        except (TypeError, ValueError):
            origin = ()
        if len(origin) != 3 or not all(math.isfinite(c) for c in origin):
            _bad(f"sensor_origin must be three finite numbers (metres), got {self.sensor_origin!r}")
        object.__setattr__(self, "sensor_origin", origin)
        if not isinstance(self.batch_size, int) or self.batch_size < 1:
            _bad("batch_size must be >= 1")
        if self.engine not in ENGINES:
            _bad(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if self.precision not in PRECISIONS:
            _bad(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.backend not in BACKENDS:
            _bad(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.exact and (self.engine not in ("auto", "torch") or self.precision not in ("auto", "fp32")):
            _bad("exact=True is the torch fp32 path: leave engine and precision at auto")
        if self.exact and self.voxel_size:
            _bad("exact=True draws the cloud as given: leave voxel_size unset")
        if self.frame is not None and self.frame not in FRAMES:
            _bad(f"frame must be one of {FRAMES}, got {self.frame!r}")
        fr = self.frame_radius
        if fr is not None and not (isinstance(fr, (int, float)) and not isinstance(fr, bool)
                                   and math.isfinite(fr) and fr > 0):
            _bad(f"frame_radius must be a positive number of metres, got {fr!r}")

    def resolved_voxel_size(self, cfg: ModelConfig) -> float:
        """The canonical sampling (metres; 0: the cloud as given) that :func:`describe` draws a
        model of config ``cfg`` at: none for ``exact``, else ``voxel_size``, else the model's."""
        if self.exact:
            return 0.0
        return float(cfg.voxel_size if self.voxel_size is None else self.voxel_size)


@dataclass
class DescribeStats:
    """Wall-clock seconds spent in each stage of :func:`describe`.

    ``prepare_s``: reading, validation, sampling, normals, radii; ``index_s``: building the culling
    index; ``render_s`` and ``network_s``: the two stages' own time (they overlap in the
    default path, so their sum can exceed the wall time); ``extra``: engine, precision, the
    sampled cloud's size, ``torch_free`` (the checkpoint was a ModelFile and torch was not
    needed) and ``renderer`` (``culled``: the compiled culled renderer; ``numpy``: a few
    keypoints drawn in numpy in a process without the compiled kernels; ``torch``: the torch
    renderer module of the reference path, the torch rasteriser or CUDA)."""

    prepare_s: float = 0.0
    render_s: float = 0.0
    network_s: float = 0.0
    keypoints: int = 0
    index_s: float = 0.0
    extra: dict = field(default_factory=dict)
