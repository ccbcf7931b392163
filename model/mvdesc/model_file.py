"""Checkpoint files without torch: which file to use, its header, its tensors as numpy arrays.

:mod:`mvdesc.checkpoint` builds the torch model from what is read here (one reader for both);
the torch-free inference path (:func:`mvdesc.inference.describe` given a :class:`ModelFile`)
needs no more than this. The file layout is in :mod:`mvdesc.checkpoint`.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from . import CHECKPOINT_ENV
from .config import ModelConfig

FORMAT = "mvdesc-checkpoint"
FORMAT_VERSION = 1
BUNDLED_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_CHECKPOINT = BUNDLED_DIR / "default.safetensors"
# the checkpoints the package ships, by name (``--checkpoint NAME``): the default (local keypoint
# frame, 2 in-plane rotations: fast, any orientation), local-frame (the same frame, 4 rotations: a
# little more accurate at twice the network's work) and upright (the checkpoint's up frame, 4
# rotations: the most accurate on upright scans, weaker on turned ones)
BUNDLED = {"default": DEFAULT_CHECKPOINT, "local-frame": BUNDLED_DIR / "local-frame.safetensors",
           "upright": BUNDLED_DIR / "upright.safetensors"}
# numpy dtype -> the name torch gives it: the digests hash torch's names (checkpoints predate this reader)
TORCH_DTYPE_NAMES = {np.dtype(np.float32): "torch.float32", np.dtype(np.float64): "torch.float64",
                     np.dtype(np.float16): "torch.float16", np.dtype(np.int64): "torch.int64",
                     np.dtype(np.int32): "torch.int32", np.dtype(np.int16): "torch.int16",
                     np.dtype(np.int8): "torch.int8", np.dtype(np.uint8): "torch.uint8", np.dtype(np.bool_): "torch.bool"}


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


def digest_tensors(entries: Iterable[tuple[str, str, tuple[int, ...], bytes]]) -> str:
    """sha256 of tensors given as ``(name, torch dtype name, shape, raw bytes)``, hashed in name
    order: name, dtype, the shape as a JSON list, the bytes (the checkpoint's ``sha256``)."""
    h = hashlib.sha256()
    for name, dtype, shape, data in sorted(entries, key=lambda e: e[0]):
        h.update(name.encode())
        h.update(dtype.encode())
        h.update(json.dumps(list(shape)).encode())
        h.update(data)
    return h.hexdigest()


def part_sha256(tensors: dict[str, np.ndarray], renderer: bool) -> str:
    """Digest of the renderer's tensors (``renderer.*``; ``renderer`` True) or of all the others
    (the network an export depends on), each hashed as ``name:dtype:shape`` then its bytes,
    in name order: the keys of the inference caches (:mod:`mvdesc.engines`)."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        if name.startswith("renderer.") != renderer:
            continue
        t = np.ascontiguousarray(tensors[name])
        h.update(f"{name}:{TORCH_DTYPE_NAMES[t.dtype]}:{tuple(t.shape)}".encode())
        h.update(t.tobytes())
    return h.hexdigest()


def read_header(path: str | Path) -> tuple[dict[str, str], ModelConfig, dict[str, Any]]:
    """A checkpoint's header metadata, its model config and its ``meta``, checked: format,
    version, config. Raises :class:`CheckpointError`."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="numpy") as f:
            header = dict(f.metadata() or {})
    except Exception as exc:
        raise CheckpointError(f"{path}: not a readable safetensors checkpoint ({exc})") from exc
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
    return header, cfg, meta


@dataclass(eq=False)  # compared and hashed by identity: engines and torch models are cached per object
class ModelFile:
    """A checkpoint read without torch: its config, tensor digest, metadata, path and tensors
    (name -> numpy array, the model's ``state_dict`` values).
    :func:`mvdesc.checkpoint.model_of_file` builds its torch model (once per device)."""

    cfg: ModelConfig
    sha256: str
    meta: dict[str, Any] = field(default_factory=dict)
    path: str = ""
    tensors: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def model_id(self) -> str:
        return f"mvdesc-{self.sha256[:12]}"


def read_model_file(path: str | Path | None = None) -> ModelFile:
    """Read an mvdesc checkpoint file (``path``, else :func:`resolve_checkpoint`'s choice) without
    torch, verifying format and checksum. Raises :class:`CheckpointError`; a folder (the
    published weights) or tensors numpy cannot hold (bf16) are a ``CheckpointError`` too: load
    those with :func:`mvdesc.checkpoint.load_model`."""
    from safetensors.numpy import load_file

    p = resolve_checkpoint(path)
    if not p.exists():
        raise CheckpointError(f"{p}: no such checkpoint file or folder")
    if p.is_dir():
        raise CheckpointError(f"{p}: a folder of published weights is imported with torch (mvdesc.checkpoint.load_model)")
    header, cfg, meta = read_header(p)
    try:
        tensors = load_file(str(p))
        digest = digest_tensors((k, TORCH_DTYPE_NAMES[v.dtype], v.shape, np.ascontiguousarray(v).tobytes())
                                for k, v in tensors.items())
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{p}: tensors numpy cannot read ({exc})") from exc
    if header.get("sha256") != digest:
        raise CheckpointError(f"{p}: checksum mismatch (header {header.get('sha256')}, tensors {digest})")
    return ModelFile(cfg=cfg, sha256=digest, meta=meta, path=str(p), tensors=tensors)
