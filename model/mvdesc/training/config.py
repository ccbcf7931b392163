"""Training configuration: one frozen dataclass, loaded from defaults, a config file and
``key=value`` overrides (in that order).

Defaults are the published schedule (``shared/docs/published-model.md`` section 3, and the
authors' training script): Adam 1e-3 for the network; the renderer's own Adam 1e-3 stepped
every 10th iteration on that iteration's gradients, clipped by value at 1e-3 (the views are
differentiated, and the viewpoint range loss (weight 1) added, only on those iterations);
both x0.1 every 4 epochs; 16 epochs; one fragment pair and 24 matching point pairs per step;
batch-hard triplet loss (margin 1). Lengths in metres.

Config files: ``.toml``, ``.json``, ``.yaml``/``.yml`` (YAML needs PyYAML). The model lives
under the ``model`` key (``[model.render]``, ``[model.net]`` in TOML); overrides use dotted
keys: ``model.net.fusion=max``, ``lr=1e-4``, ``val_scenes=["a","b"]``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from ..config import ModelConfig
from ..errors import InputError
from ..losses import METRIC_LOSSES
from .augment import AugmentSettings

PRECISIONS = ("fp32", "bf16")
DEVICES = ("cpu", "cuda")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run (the data folder and run folder are arguments)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    seed: int = 0
    # which stream of pair orders, point pairs and augmentations the steps draw; validation and the
    # cached candidates keep ``seed``. A run that goes on from another (--init) sets a new one, so
    # its steps do not replay the batches the earlier run drew at the same step numbers
    data_stream: int = 0
    # schedule (published)
    epochs: int = 16
    steps_per_epoch: int = 0  # 0: one step per training pair (divided by the number of processes)
    max_steps: int = 0  # 0: epochs x steps_per_epoch
    point_pairs: int = 24  # matching point pairs per step (per process): the triplet batch
    lr: float = 1e-3
    renderer_lr: float = 1e-3
    renderer_every: int = 10  # every N-th iteration is a renderer step (soft backward + range loss + its Adam)
    renderer_clip: float = 1e-3  # clip the renderer's gradients by value (0: off)
    lr_decay: float = 0.1
    lr_decay_epochs: int = 4
    margin: float = 1.0
    loss: str = "batch_hard"  # metric loss: batch_hard (published) or info_nce (every negative weighted, no collapse)
    warmup_loss: str = ""  # loss of the first warmup_steps steps ("" : none), e.g. info_nce before batch_hard
    warmup_steps: int = 0
    temperature: float = 0.1  # info_nce temperature on cosine similarities
    range_weight: float = 1.0
    # a teacher the descriptors are also pulled toward (a checkpoint or bundled name; "": none): the
    # loss adds teacher_weight x (mean(1 - cos) + teacher_relational x KL of the batch's similarities at
    # teacher_temperature), on the same views; so a student of another shape keeps what the teacher knows
    teacher: str = ""
    teacher_weight: float = 1.0
    teacher_relational: float = 1.0
    teacher_temperature: float = 0.05
    # data
    min_overlap: float = 0.3  # pairs kept for training/validation
    overlap_voxel: float = 0.025  # voxel of the downsampled clouds the overlap is computed on
    overlap_tolerance: float = 0.0375  # a point overlaps when the other fragment has a point this close
    match_tolerance: float = 0.015  # a matching point pair is at most this far apart under the truth
    min_separation: float = 0.1  # anchors of one batch at least this far apart (no near-duplicate negatives)
    max_candidates: int = 5000  # cached matching candidates per pair
    rotate_degrees: float = 0.0  # random rotation of the second fragment per step, up to this angle
    # low-overlap pairs (overlap below low_overlap): drawn low_overlap_weight times as often in each
    # epoch's order (1: every pair alike, the order runs have always used), and val_low_pairs more
    # validation pairs among them, reported as val_low_* (3DLoMatch's case; val_low_pairs 0: none)
    low_overlap: float = 0.3
    low_overlap_weight: float = 1.0
    # augmentations of each fragment, independently (mvdesc.training.augment; all off by default)
    aug_so3: float = 0.0  # share of fragments turned by a uniform random rotation
    aug_gravity: float = 0.0  # share of the others turned about aug_gravity_axis
    aug_gravity_axis: tuple[float, ...] = (0.0, -1.0, 0.0)  # fragment frame (RGB-D: the first camera's up, -y)
    aug_voxel: float = 0.0  # share voxel-downsampled at a size in aug_voxel_range (metres)
    aug_voxel_range: tuple[float, ...] = (0.01, 0.03)
    aug_keep: float = 0.0  # share randomly subsampled to a fraction in aug_keep_range
    aug_keep_range: tuple[float, ...] = (0.3, 1.0)
    aug_noise_max: float = 0.0  # Gaussian point noise, standard deviation uniform in [0, this] metres
    radius: float = 0.0  # point radius (0: the model's default_radius)
    knn: int = 30  # neighbours for normals (fragments without normals; oriented toward the origin)
    crop_radius: float = 0.0  # backward-only crop of the soft gradient around each keypoint (0: whole cloud, as published)
    # validation (held-out scenes)
    val_scenes: tuple[str, ...] = ()
    val_fraction: float = 0.1  # when val_scenes is empty: this share of the scenes (seeded)
    val_pairs: int = 8
    val_keypoints: int = 250
    val_every: int = 0  # steps between validations (0: at every epoch end)
    val_ransac_iterations: int = 10_000
    val_low_pairs: int = 0
    val_at_start: bool = False  # validate once before the first step of a new run (the --init model's figures)
    # runtime
    device: str = "cpu"
    precision: str = "fp32"
    backend: str = "auto"
    threads: int = 0  # torch threads (0: torch's default)
    compile: bool = False  # torch.compile the network (the same graph; needs a C++ compiler)
    log_every: int = 1
    checkpoint_every: int = 0  # extra checkpoints every N steps (0: only per epoch and on interrupt)
    progress: bool = True
    tensorboard: bool = True
    plots: bool = True

    def __post_init__(self) -> None:
        checks = [
            (self.epochs >= 1, "epochs must be >= 1"),
            (self.steps_per_epoch >= 0 and self.max_steps >= 0, "steps_per_epoch and max_steps must be >= 0"),
            (self.point_pairs >= 2, "point_pairs must be >= 2 (the triplet loss needs negatives)"),
            (self.lr > 0 and self.renderer_lr >= 0, "lr must be > 0 and renderer_lr >= 0"),
            (self.renderer_every >= 1, "renderer_every must be >= 1"),
            (self.renderer_clip >= 0, "renderer_clip must be >= 0"),
            (0 < self.lr_decay <= 1 and self.lr_decay_epochs >= 1, "need 0 < lr_decay <= 1 and lr_decay_epochs >= 1"),
            (0 <= self.min_overlap <= 1, "min_overlap must be in [0, 1]"),
            (min(self.overlap_voxel, self.overlap_tolerance, self.match_tolerance) > 0, "voxel and tolerances must be > 0"),
            (self.min_separation >= 0 and self.crop_radius >= 0 and self.radius >= 0, "lengths must be >= 0"),
            (self.max_candidates >= self.point_pairs, "max_candidates must be >= point_pairs"),
            (0 <= self.val_fraction < 1, "val_fraction must be in [0, 1)"),
            (all(0 <= p <= 1 for p in (self.aug_so3, self.aug_gravity, self.aug_voxel, self.aug_keep)),
             "aug_so3, aug_gravity, aug_voxel and aug_keep are probabilities in [0, 1]"),
            (len(self.aug_gravity_axis) == 3 and any(self.aug_gravity_axis), "aug_gravity_axis must be a non-zero 3-vector"),
            (len(self.aug_voxel_range) == 2 and 0 < self.aug_voxel_range[0] <= self.aug_voxel_range[1],
             "aug_voxel_range must be [low, high] metres with 0 < low <= high"),
            (len(self.aug_keep_range) == 2 and 0 < self.aug_keep_range[0] <= self.aug_keep_range[1] <= 1,
             "aug_keep_range must be [low, high] with 0 < low <= high <= 1"),
            (self.aug_noise_max >= 0, "aug_noise_max must be >= 0"),
            (self.val_pairs >= 0 and self.val_keypoints >= 1, "val_pairs >= 0 and val_keypoints >= 1"),
            (0 < self.low_overlap <= 1 and self.low_overlap_weight > 0 and self.val_low_pairs >= 0,
             "low_overlap must be in (0, 1], low_overlap_weight > 0 and val_low_pairs >= 0"),
            (self.loss in METRIC_LOSSES and self.warmup_loss in METRIC_LOSSES + ("",),
             f"loss and warmup_loss must be one of {METRIC_LOSSES}"),
            (self.warmup_steps >= 0 and self.temperature > 0, "warmup_steps must be >= 0 and temperature > 0"),
            (self.teacher_weight >= 0 and self.teacher_relational >= 0 and self.teacher_temperature > 0,
             "teacher_weight and teacher_relational must be >= 0 and teacher_temperature > 0"),
            (self.device in DEVICES, f"device must be one of {DEVICES}"),
            (self.precision in PRECISIONS, f"precision must be one of {PRECISIONS}"),
            (self.log_every >= 1 and self.threads >= 0, "log_every >= 1, threads >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise InputError("bad_config", message)

    @property
    def augment(self) -> AugmentSettings:
        """The augmentation settings (:mod:`mvdesc.training.augment`)."""
        return AugmentSettings(so3=self.aug_so3, gravity=self.aug_gravity, gravity_axis=tuple(self.aug_gravity_axis),
                               voxel=self.aug_voxel, voxel_range=tuple(self.aug_voxel_range), keep=self.aug_keep,
                               keep_range=tuple(self.aug_keep_range), noise_max=self.aug_noise_max)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return json.loads(json.dumps(d))  # tuples -> lists: plain JSON

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        d = dict(d)
        model = d.pop("model", {})
        if not isinstance(model, dict):
            raise InputError("bad_config", "model must be a table of model settings")
        hints = get_type_hints(cls)
        known = {f.name for f in fields(cls)} - {"model"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError("bad_config", f"unknown training setting(s) {unknown}; known: {sorted(known)}")
        kwargs = {k: _coerce(k, v, hints[k]) for k, v in d.items()}
        try:
            model_cfg = ModelConfig.from_dict(model)
        except (ValueError, TypeError) as exc:
            raise InputError("bad_config", f"model: {exc}") from None
        return cls(model=model_cfg, **kwargs)


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Check/convert one setting to its declared type (ints accepted for floats)."""
    if get_origin(hint) is tuple:
        if isinstance(value, str):
            value = [v for v in value.split(",") if v]
        if not isinstance(value, (list, tuple)):
            raise InputError("bad_config", f"{name} must be a list")
        inner = get_args(hint)[0]
        return tuple(_coerce(name, v, inner) for v in value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise InputError("bad_config", f"{name} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise InputError("bad_config", f"{name} must be an integer, got {value!r}")
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise InputError("bad_config", f"{name} must be a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise InputError("bad_config", f"{name} must be a string, got {value!r}")
    return value  # pragma: no cover - every field has one of the types above


def read_config_file(path: str | Path) -> dict[str, Any]:
    """A config file as a nested dict (TOML, JSON or YAML by suffix)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("config_not_found", f"{p}: no such config file")
    text = p.read_text()
    suffix = p.suffix.lower()
    try:
        if suffix == ".toml":
            try:
                import tomllib
            except ImportError:  # Python 3.10
                import tomli as tomllib
            data = tomllib.loads(text)
        elif suffix == ".json":
            data = json.loads(text)
        elif suffix in (".yaml", ".yml"):
            try:
                import yaml
            except ImportError:
                raise InputError("config_unsupported", f"{p}: YAML configs need PyYAML (pip install pyyaml)") from None
            data = yaml.safe_load(text) or {}
        else:
            raise InputError("config_unsupported", f"{p}: config files are .toml, .json, .yaml or .yml")
    except InputError:
        raise
    except Exception as exc:
        raise InputError("bad_config", f"{p}: cannot be parsed ({exc})") from None
    if not isinstance(data, dict):
        raise InputError("bad_config", f"{p}: the top level must be a table of settings")
    return data


def parse_value(text: str) -> Any:
    """An override's value: JSON when it parses (numbers, true/false, lists, quoted strings),
    else the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def apply_overrides(d: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """``key=value`` (dotted keys for nested tables) applied onto a copy of ``d``."""
    out = json.loads(json.dumps(d))
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError("bad_override", f"override {item!r} must look like key=value (e.g. lr=1e-4)")
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError("bad_override", f"override {item!r}: {part} is not a table")
        node[parts[-1]] = parse_value(raw.strip())
    return out


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Deep merge: tables merge key by key, everything else replaces."""
    out = dict(base)
    for k, v in extra.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def given_keys(path: str | Path | None = None, overrides: list[str] | None = None) -> frozenset[str]:
    """The dotted keys a config file and ``key=value`` overrides set (``model.frame``, ``lr``, ...):
    what a user asked for, whether or not its value is the default's."""
    def leaves(d: dict[str, Any], prefix: str = "") -> set[str]:
        return set().union(*(leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
                             for k, v in d.items()))

    keys = leaves(read_config_file(path)) if path is not None else set()
    return frozenset(keys | {item.partition("=")[0].strip() for item in overrides or []})


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                base: dict[str, Any] | None = None) -> TrainConfig:
    """Defaults (or ``base``, e.g. a resumed run's config) <- config file <- overrides."""
    d = base if base is not None else TrainConfig().to_dict()
    if path is not None:
        d = merge(d, read_config_file(path))
    d = apply_overrides(d, overrides or [])
    return TrainConfig.from_dict(d)
