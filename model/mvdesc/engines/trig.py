"""The viewpoints' trigonometry on disk, for processes that build their cameras without torch.

torch's float32 ``sin``/``cos`` are not numpy's, bit for bit, so the torch-free path cannot
compute the renderer's viewpoints itself: building the OpenVINO engine of a torch model writes
them (:func:`write_viewpoint_trig`, keyed by the renderer's tensors and torch's version), and a
later process that read the checkpoint as a :class:`~mvdesc.model_file.ModelFile` reads them
back by the file's tensors (:func:`read_viewpoint_trig`). Where the entry is missing (a
machine's first run of a checkpoint), :func:`mvdesc.inference.describe` loads the torch model,
which writes it.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model_file import ModelFile, part_sha256
from .cache import entry_path, numpy_state, torch_version

if TYPE_CHECKING:
    from torch import nn

TRIG_FORMAT = 1


def _trig_key(renderer_sha256: str) -> dict:
    return {"format": TRIG_FORMAT, "renderer_sha256": renderer_sha256, "torch": torch_version()}


def write_viewpoint_trig(net: nn.Module, folder: Path | None = None) -> None:
    """Keep ``net``'s :meth:`~mvdesc.render.renderer.MultiViewRenderer.viewpoint_trig` in the
    disk cache, keyed by the renderer's tensors and torch's version, for processes that build
    their cameras without torch (:func:`read_viewpoint_trig`). Written atomically; an
    unwritable cache is skipped (those processes then load torch)."""
    key = _trig_key(part_sha256(numpy_state(net), renderer=True))
    path = entry_path(folder, "cameras", key).with_suffix(".npz")
    if read_viewpoint_trig_entry(path, key) is not None:
        return
    trig = net.renderer.viewpoint_trig()
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, key=np.array(json.dumps(key, sort_keys=True)), **trig)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()


def read_viewpoint_trig_entry(path: Path, key: dict) -> dict[str, np.ndarray] | None:
    """The arrays of the ``.npz`` entry at ``path`` when it was written for ``key``, else None."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if json.loads(str(z["key"])) != key:
                return None
            return {k: z[k] for k in z.files if k != "key"}
    except Exception:  # noqa: BLE001 - missing, corrupt or foreign
        return None


def read_viewpoint_trig(mf: ModelFile, folder: Path | None = None) -> dict[str, np.ndarray] | None:
    """The viewpoint trigonometry :func:`write_viewpoint_trig` kept for ``mf``'s renderer, or
    None when this torch version has not written it yet."""
    key = _trig_key(part_sha256(mf.tensors, renderer=True))
    return read_viewpoint_trig_entry(entry_path(folder, "cameras", key).with_suffix(".npz"), key)
