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
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file

from . import __version__
from .config import ModelConfig
from .devices import resolve_device
from .io.atomic import atomic_write
from .model_file import (  # noqa: F401  (BUNDLED, DEFAULT_CHECKPOINT, NoCheckpoint, default_checkpoint: re-exported, the checkpoint API predates model_file)
    BUNDLED,
    DEFAULT_CHECKPOINT,
    FORMAT,
    FORMAT_VERSION,
    CheckpointError,
    ModelFile,
    NoCheckpoint,
    default_checkpoint,
    digest_tensors,
    read_model_file,
    resolve_checkpoint,
)
from .network import MVDescModel

PUBLISHED_PARTS = ("renderer", "cnn", "pool", "embed")
# published part -> (our submodule prefix)
PUBLISHED_PREFIX = {"renderer": "renderer.", "cnn": "cnn.", "pool": "fusion.", "embed": "embed."}
FILE_MODE = 0o644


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
    """Digest of a state dict: names, dtypes, shapes and raw bytes, in name order
    (:func:`~mvdesc.model_file.digest_tensors`)."""
    entries = []
    for name, t in state.items():
        t = t.detach().cpu().contiguous()
        entries.append((name, str(t.dtype), tuple(t.shape), t.view(torch.uint8).numpy().tobytes() if t.numel() else b""))
    return digest_tensors(entries)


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


def model_from_file(mf: ModelFile, map_location: str | torch.device = "cpu") -> "LoadedModel":
    """The torch model of a :class:`~mvdesc.model_file.ModelFile`'s config and tensors, in eval mode."""
    model = MVDescModel(mf.cfg)
    state = {k: torch.from_numpy(np.array(v)) for k, v in mf.tensors.items()}  # writable copies
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{mf.path}: tensors do not fit the model config ({exc})") from exc
    model.to(map_location).eval()
    return LoadedModel(model=model, sha256=mf.sha256, meta=mf.meta, path=mf.path)


# ModelFile -> its last built LoadedModel; an entry lives as long as its ModelFile
_models_of_files: "weakref.WeakKeyDictionary[ModelFile, LoadedModel]" = weakref.WeakKeyDictionary()


def model_of_file(mf: ModelFile, device: str | torch.device = "cpu") -> LoadedModel:
    """:func:`model_from_file` on ``device``, built once and kept with ``mf`` (rebuilt when
    another device is asked for), so that the engines cached per model serve every call."""
    loaded = _models_of_files.get(mf)
    if loaded is None or str(loaded.model.renderer.proj_mat.device) != str(device):
        loaded = _models_of_files[mf] = model_from_file(mf, device)
    return loaded


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> LoadedModel:
    """Rebuild a model from a checkpoint file alone, verifying format and checksum
    (:func:`~mvdesc.model_file.read_model_file`)."""
    return model_from_file(read_model_file(Path(path)), map_location)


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
