"""The disk cache of the inference engines (:func:`cache_dir`: ``$MVDESC_CACHE_DIR``, else
``$XDG_CACHE_HOME/mvdesc`` or ``~/.cache/mvdesc``).

An entry is named by the digest of its key: for the OpenVINO export of a network
(:func:`export_key_of`), the sha256 of the network's tensors (all but the renderer's), the input
shape and the mvdesc, torch and OpenVINO versions, so a new process skips tracing, conversion
and compilation. An entry that does not read back, or whose recorded key differs, is rebuilt by
its writer (:mod:`mvdesc.engines.openvino_engine`, :mod:`mvdesc.engines.trig`).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model_file import part_sha256

if TYPE_CHECKING:
    from torch import nn

CACHE_ENV = "MVDESC_CACHE_DIR"
CACHE_FORMAT = 1


def cache_dir() -> Path:
    """Where exported networks are kept: ``$MVDESC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mvdesc``,
    else ``~/.cache/mvdesc``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mvdesc"


def numpy_state(net: nn.Module) -> dict[str, np.ndarray]:
    """A torch model's ``state_dict`` as numpy arrays (on the host)."""
    return {k: v.detach().cpu().contiguous().numpy() for k, v in net.state_dict().items()}


def torch_version() -> str:
    """torch's version, without importing torch (the torch-free path checks the caches' keys)."""
    if "torch" in sys.modules:
        return sys.modules["torch"].__version__
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("torch")
    except PackageNotFoundError:
        return "none"


def export_key_of(network_sha256: str, cfg, image_size: int, views: int) -> dict:
    """Everything an exported network depends on (its tensors' digest, ``cfg`` a
    :class:`~mvdesc.config.ModelConfig`, the input shape, the versions); its digest names the
    cache entry."""
    from .. import __version__
    from .._openvino import openvino

    ov = openvino()

    return {"format": CACHE_FORMAT, "network_sha256": network_sha256, "input": [views, image_size, image_size],
            "rotations": cfg.net.num_rotations, "fusion": cfg.net.fusion, "mvdesc": __version__,
            "torch": torch_version(), "openvino": ov.__version__}


def network_sha256(net: nn.Module) -> str:
    """Digest of the tensors the exported network depends on (everything but the renderer)."""
    return part_sha256(numpy_state(net), renderer=False)


def export_key(net: nn.Module, image_size: int, views: int) -> dict:
    """:func:`export_key_of` a torch model (the digest of its tensors but the renderer's)."""
    return export_key_of(network_sha256(net), net.cfg, image_size, views)


def entry_path(folder: Path | None, kind: str, key: dict) -> Path:
    """The cache entry of ``kind`` (a sub-folder) for ``key``, under ``folder`` (default :func:`cache_dir`)."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]
    return (folder or cache_dir()) / kind / digest


def cached_export(key: dict, folder: Path | None = None, kind: str = "openvino"):
    """The OpenVINO model of the disk-cache entry of ``kind`` with ``key`` (:func:`export_key_of`;
    the int8 entries have their own kind and key), or None when there is none (missing, corrupt or
    written for another key)."""
    from .._openvino import openvino

    ov = openvino()

    entry = entry_path(folder, kind, key)
    try:
        if json.loads((entry / "key.json").read_text()) == key:
            return ov.Core().read_model(str(entry / "network.xml"))
    except Exception:  # noqa: BLE001 - missing, corrupt or foreign
        pass
    return None
