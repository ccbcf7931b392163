"""Checkpoints: one safetensors file with the weights, the model config and metadata.

Layout of a checkpoint file (``.safetensors``): tensors = the model's ``state_dict``;
header metadata (strings) =

* ``format``: ``"mvdesc-checkpoint"``; ``format_version``: ``"1"``
* ``config``: JSON of :class:`~mvdesc.config.ModelConfig`
* ``meta``: JSON object (``trained_on``, ``source``, ``license``, ``metrics``, ``created``, ...)
* ``sha256``: digest of the tensors (names, dtypes, shapes and bytes, in name order),
  checked on load.

Nothing is unpickled: the safetensors format holds raw tensors, and the published ``.pth``
files are read with ``torch.load(weights_only=True)``.

Files are written atomically with mode 0644 (readable by a service running as another user).
Which checkpoint is used (:func:`resolve_checkpoint`): the path given, else
``$MVDESC_CHECKPOINT``, else the bundled default ``mvdesc/weights/default.safetensors``
(:func:`default_checkpoint`, package data) when the package carries one.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from . import CHECKPOINT_ENV, __version__
from .config import ModelConfig
from .devices import resolve_device
from .io.atomic import atomic_write
from .network import MVDescModel

FORMAT = "mvdesc-checkpoint"
FORMAT_VERSION = 1
PUBLISHED_PARTS = ("renderer", "cnn", "pool", "embed")
# published part -> (our submodule prefix)
PUBLISHED_PREFIX = {"renderer": "renderer.", "cnn": "cnn.", "pool": "fusion.", "embed": "embed."}
BUNDLED_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_CHECKPOINT = BUNDLED_DIR / "default.safetensors"
# the checkpoints the package ships, by name (``--checkpoint NAME``): the default (local keypoint
# frame, 2 in-plane rotations: fast, any orientation), local-frame (the same frame, 4 rotations: a
# little more accurate at twice the network's work) and upright (the checkpoint's up frame, 4
# rotations: the most accurate on upright scans, weaker on turned ones)
BUNDLED = {"default": DEFAULT_CHECKPOINT, "local-frame": BUNDLED_DIR / "local-frame.safetensors",
           "upright": BUNDLED_DIR / "upright.safetensors"}
FILE_MODE = 0o644


class CheckpointError(ValueError):
    """A checkpoint that cannot be read, fails its checksum, or does not fit the model.
    ``code``: a stable reason (``checkpoint_invalid``, ``no_checkpoint``)."""

    code = "checkpoint_invalid"


class NoCheckpoint(CheckpointError):
    """No checkpoint was given and the package carries no default one."""

    code = "no_checkpoint"


def default_checkpoint() -> Path | None:
    """The bundled default checkpoint (``mvdesc/weights/default.safetensors``), or None when
    this installation carries none."""
    return DEFAULT_CHECKPOINT if DEFAULT_CHECKPOINT.is_file() else None


def resolve_checkpoint(path: str | Path | None = None) -> Path:
    """The checkpoint to load: ``path``, else ``$MVDESC_CHECKPOINT``, else :func:`default_checkpoint`.
    A value that names no file or folder but a bundled checkpoint (:data:`BUNDLED`: ``default``,
    ``local-frame``, ``upright``) is that checkpoint. Raises :class:`NoCheckpoint` when there is none."""
    for given in (path, os.environ.get(CHECKPOINT_ENV)):
        name = "" if given is None else str(given)
        if name == "":
            continue
        if Path(name).exists() or name not in BUNDLED:
            return Path(given)
        if not BUNDLED[name].is_file():
            raise NoCheckpoint(f"this installation has no bundled {name!r} checkpoint")
        return BUNDLED[name]
    default = default_checkpoint()
    if default is None:
        raise NoCheckpoint(
            f"no checkpoint given and this installation has no bundled default ({DEFAULT_CHECKPOINT} is absent): "
            f"pass --checkpoint PATH (a .safetensors file or the published weights folder) or set {CHECKPOINT_ENV}"
        )
    return default


@dataclass
class LoadedModel:
    """A model ready for inference plus where it came from."""

    model: MVDescModel
    sha256: str
    meta: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    @property
    def model_id(self) -> str:
        return f"mvdesc-{self.sha256[:12]}"


def state_sha256(state: dict[str, torch.Tensor]) -> str:
    """Digest of a state dict: names, dtypes, shapes and raw bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(name.encode())
        h.update(str(t.dtype).encode())
        h.update(json.dumps(list(t.shape)).encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def save_checkpoint(model: MVDescModel, path: str | Path, meta: dict[str, Any] | None = None) -> str:
    """Write ``model`` to ``path`` (safetensors). Returns the sha256 of its tensors."""
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    digest = state_sha256(state)
    meta = dict(meta or {})
    meta.setdefault("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    meta.setdefault("mvdesc_version", __version__)
    header = {
        "format": FORMAT,
        "format_version": str(FORMAT_VERSION),
        "config": json.dumps(model.cfg.to_dict()),
        "meta": json.dumps(meta),
        "sha256": digest,
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a service running as another user must be able to read it, whatever the umask
    atomic_write(path, lambda tmp: save_file(state, str(tmp), metadata=header), mode=FILE_MODE)
    return digest


def read_checkpoint_header(path: str | Path) -> dict[str, str]:
    try:
        with safe_open(str(path), framework="pt") as f:
            return dict(f.metadata() or {})
    except Exception as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from exc


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> LoadedModel:
    """Rebuild a model from a checkpoint file alone, verifying format and checksum."""
    header = read_checkpoint_header(path)
    if header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an mvdesc checkpoint (format={header.get('format')!r})")
    version = int(header.get("format_version", "0"))
    if version > FORMAT_VERSION:
        raise CheckpointError(f"{path}: format version {version} is newer than this mvdesc ({FORMAT_VERSION})")
    try:
        cfg = ModelConfig.from_dict(json.loads(header["config"]))
        meta = json.loads(header.get("meta", "{}"))
    except (KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: bad config in header ({exc})") from exc
    state = load_file(str(path), device="cpu")
    digest = state_sha256(state)
    if header.get("sha256") != digest:
        raise CheckpointError(f"{path}: checksum mismatch (header {header.get('sha256')}, tensors {digest})")
    model = MVDescModel(cfg)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: tensors do not fit the model config ({exc})") from exc
    model.to(map_location).eval()
    return LoadedModel(model=model, sha256=digest, meta=meta, path=str(path))


def _published_files(folder: Path) -> dict[str, Path]:
    files = {}
    for part in PUBLISHED_PARTS:
        found = sorted(folder.glob(f"net_{part}_*.pth"))
        if len(found) != 1:
            raise CheckpointError(
                f"{folder}: expected one net_{part}_<epoch>.pth (the published MVDesc layout), found {len(found)}"
            )
        files[part] = found[0]
    return files


def import_published(folder: str | Path, cfg: ModelConfig | None = None) -> tuple[MVDescModel, dict[str, Any]]:
    """Build a model from the authors' four ``net_{renderer,cnn,pool,embed}_<epoch>.pth`` files.

    Every tensor in the files must be used and every model tensor must be filled; values are
    copied bit for bit. The renderer's ``proj_mat`` must equal the projection we compute.
    """
    folder = Path(folder)
    cfg = cfg or ModelConfig()
    files = _published_files(folder)
    model = MVDescModel(cfg)
    target = model.state_dict()
    filled: dict[str, torch.Tensor] = {}
    for part, fpath in files.items():
        try:
            sd = torch.load(fpath, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise CheckpointError(f"{fpath}: cannot be read with weights_only=True ({exc})") from exc
        for key, value in sd.items():
            name = PUBLISHED_PREFIX[part] + key
            if name not in target:
                raise CheckpointError(f"{fpath}: key {key!r} has no place in the model ({name})")
            if tuple(value.shape) != tuple(target[name].shape):
                raise CheckpointError(f"{fpath}: {key} has shape {tuple(value.shape)}, model wants {tuple(target[name].shape)}")
            filled[name] = value.detach().to(target[name].dtype).clone()
    missing = sorted(set(target) - set(filled))
    if missing:
        raise CheckpointError(f"{folder}: the published files lack {missing}")
    if not torch.equal(filled["renderer.proj_mat"], target["renderer.proj_mat"]):
        raise CheckpointError(f"{folder}: proj_mat differs from the configured projection")
    model.load_state_dict(filled, strict=True)
    epochs = {p: f.stem.rsplit("_", 1)[-1] for p, f in files.items()}
    meta = {
        "source": "published MVDesc weights (craigleili/3DLocalMultiViewDesc, scripts/ours_3dmatch)",
        "trained_on": "3DMatch training scenes (authors' release)",
        "license": "MIT (the paper authors' repository)",
        "epochs": epochs,
        "files": {p: hashlib.sha256(f.read_bytes()).hexdigest() for p, f in files.items()},
    }
    return model.eval(), meta


def load_model(path: str | Path | None = None, device: str | torch.device = "cpu") -> LoadedModel:
    """Load a model from an mvdesc checkpoint file or a folder of published weights; without a
    path, from ``$MVDESC_CHECKPOINT`` or the bundled default (:func:`resolve_checkpoint`).
    ``device`` is checked first (InputError ``device_unavailable`` for CUDA without a GPU)."""
    device = resolve_device(device)
    p = resolve_checkpoint(path)
    if not p.exists():
        raise CheckpointError(f"{p}: no such checkpoint file or folder")
    if p.is_dir():
        model, meta = import_published(p)
        state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
        return LoadedModel(model=model.to(device).eval(), sha256=state_sha256(state), meta=meta, path=str(p))
    return load_checkpoint(p, map_location=device)
