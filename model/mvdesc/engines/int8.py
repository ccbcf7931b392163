"""int8: a network's OpenVINO export quantised after training (NNCF), kept in the engines' disk cache.

The quantised model is made once per network by :func:`quantise` from view stacks of simulated
TRAINING scans (never the scene a result is measured on) and written to the cache entry of kind
``openvino-int8`` under the fp32 export's key plus :data:`RECIPE` (:func:`int8_key`); the OpenVINO
engine reads it back with OpenVINO alone (:func:`cached_int8`). NNCF is needed only to make the
entry (``pip install nncf``; it is not a dependency of mvdesc). Without an entry, precision int8 is
refused with ``engine_unavailable``, never quantised on the fly from a user's own data.

A bundled checkpoint's int8 model can also ship with the package (:data:`SHIPPED`, one folder per
network, written by :func:`ship`): :func:`cached_int8` falls back to it, so precision int8 needs no
NNCF and no first run there, and ``auto`` may choose it (:func:`~mvdesc.engines.selection.auto_precision`).
A shipped model is matched on what the network is (its tensors' digest, input shape, rotations,
fusion, the recipe), not on the versions of the tools that made it: the IR is read by any later OpenVINO.

The recipe: NNCF's mixed preset (weights symmetric per output channel, activations asymmetric per
tensor), activation ranges from the mean of per-batch quantiles rather than the extremes, the
first convolution and its instance norm left in fp32 (the depth images and the first feature
maps are where a per-tensor int8 range loses most), and the descriptor's L2 normalisation left in
fp32 (so descriptors stay unit vectors). Each choice is measured in
``benchmarks/studies/int8_fidelity.py``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from .cache import cached_export, entry_path

if TYPE_CHECKING:
    from torch import nn

KIND = "openvino-int8"
RECIPE = {"tool": "nncf.quantize", "preset": "mixed", "activation_ranges": "mean_quantile",
          "fp32": "layer1 conv + norm, output normalisation", "calibration_batch": 16}
NORMALISATION = ("ReduceL2", "Maximum", "Divide")  # the descriptor's L2 normalisation (and nothing else in the network)


def int8_key(export_key: dict) -> dict:
    """The cache key of the int8 model of the network whose fp32 export has ``export_key``."""
    return {**export_key, "int8": RECIPE}


# int8 models shipped with the package: SHIPPED / <first 16 hex digits of the network's digest> /
# network.xml, network.bin, key.json (the export key of :func:`int8_key`), calibration.json
SHIPPED = Path(__file__).resolve().parent.parent / "weights" / "int8"
SHIPPED_FIELDS = ("format", "network_sha256", "input", "rotations", "fusion", "int8")


def shipped_entry(network_sha256: str, root: Path | None = None) -> Path:
    """The folder a shipped int8 model of the network with digest ``network_sha256`` lives in."""
    return (root or SHIPPED) / network_sha256[:16]


def _shipped_key(entry: Path) -> dict:
    """The key a shipped entry records ({} when it has none or it does not parse)."""
    try:
        rec = json.loads((entry / "key.json").read_text())
    except (OSError, ValueError):
        return {}
    return rec if isinstance(rec, dict) else {}


def shipped_int8(key: dict, root: Path | None = None):
    """The shipped int8 OpenVINO model for ``key`` (:func:`int8_key`; matched on
    :data:`SHIPPED_FIELDS` only), or None when none ships (or it does not read back)."""
    from .._openvino import openvino

    ov = openvino()

    entry = shipped_entry(key["network_sha256"], root)
    rec = _shipped_key(entry)
    if rec and all(rec.get(f) == key.get(f) for f in SHIPPED_FIELDS):
        try:
            return ov.Core().read_model(str(entry / "network.xml"))
        except Exception:  # noqa: BLE001 - a broken copy: as if none shipped
            pass
    return None


def ships_int8(network_sha256: str, root: Path | None = None) -> bool:
    """Whether an int8 model of this network (its digest) ships with the package for :data:`RECIPE`
    (the package's own folder is read once per process: ``auto`` asks on every engine choice)."""
    return _ships_packaged(network_sha256) if root is None else _ships(network_sha256, root)


def _ships(network_sha256: str, root: Path) -> bool:
    rec = _shipped_key(shipped_entry(network_sha256, root))
    return rec.get("network_sha256") == network_sha256 and rec.get("int8") == RECIPE


@functools.lru_cache(maxsize=16)
def _ships_packaged(network_sha256: str) -> bool:
    return _ships(network_sha256, SHIPPED)


def cached_int8(key: dict, folder: Path | None = None):
    """The int8 OpenVINO model of the cache entry with ``key`` (:func:`int8_key`), else the one
    shipped for that network (:func:`shipped_int8`), or None when there is neither (missing,
    corrupt or written for another key)."""
    model = cached_export(key, folder, kind=KIND)
    return model if model is not None else shipped_int8(key)


def require_int8(key: dict, folder: Path | None = None):
    """:func:`cached_int8`, or an ``engine_unavailable`` error saying how to make the entry."""
    model = cached_int8(key, folder)
    if model is None:
        raise InputError("engine_unavailable", "precision int8 needs this network's int8 model, made once from simulated training "
                                             "scans: python -m benchmarks.studies.int8_fidelity --checkpoint CKPT --calib TRAIN-SCENES "
                                             "--setups recipe --save-int8 (needs pip install nncf)")
    return model


def kept_fp32(model) -> list[str]:
    """The operations of an exported network that the recipe leaves in fp32: the first convolution
    and its instance norm, and the descriptor's L2 normalisation (quantised, it would round the
    unit descriptor itself to 256 levels per tensor, and its norm with it)."""
    return [op.get_friendly_name() for op in model.get_ordered_ops()
            if (".layer1." in op.get_friendly_name() and op.get_type_name() in ("Convolution", "MVN"))
            or op.get_type_name() in NORMALISATION]


def quantise_model(model, stacks: np.ndarray):
    """``model`` (an fp32 export) quantised by :data:`RECIPE`, calibrated on ``stacks`` (N, V, S, S)
    float32 depth images (every one used)."""
    import nncf
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters
    from nncf.quantization.range_estimator import RangeEstimatorParametersSet

    b = RECIPE["calibration_batch"]
    items = [np.ascontiguousarray(stacks[i:i + b], dtype=np.float32) for i in range(0, len(stacks), b)]
    return nncf.quantize(model, nncf.Dataset(items), subset_size=len(items), preset=nncf.QuantizationPreset.MIXED,
                         ignored_scope=nncf.IgnoredScope(names=kept_fp32(model)),
                         advanced_parameters=AdvancedQuantizationParameters(
                             activations_range_estimator_params=RangeEstimatorParametersSet.MEAN_QUANTILE))


def quantise(net: nn.Module, stacks: np.ndarray, folder: Path | None = None, source: str = ""):
    """Make and keep ``net``'s int8 model: its fp32 export quantised by :data:`RECIPE` on the
    calibration ``stacks`` (N, V, S, S), written atomically to the cache entry (under ``folder``,
    default :func:`~mvdesc.engines.cache.cache_dir`) that precision int8 reads; ``source`` (what
    the stacks were drawn from) and the stacks' digest are recorded beside it. Returns the model."""
    from .._openvino import openvino
    from .cache import export_key
    from .openvino_engine import openvino_model

    ov = openvino()

    cfg = net.cfg.render
    key = int8_key(export_key(net, cfg.image_size, cfg.num_views))
    qmodel = quantise_model(openvino_model(net, cfg.image_size, cfg.num_views, folder), stacks)
    entry = entry_path(folder, KIND, key)
    tmp = entry.with_name(f"{entry.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        ov.save_model(qmodel, str(tmp / "network.xml"), compress_to_fp16=False)
        digest = hashlib.sha256(np.ascontiguousarray(stacks, dtype=np.float32).tobytes()).hexdigest()
        (tmp / "calibration.json").write_text(json.dumps({"source": source, "stacks": int(len(stacks)), "sha256": digest}))
        (tmp / "key.json").write_text(json.dumps(key, sort_keys=True))
        shutil.rmtree(entry, ignore_errors=True)
        os.replace(tmp, entry)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return require_int8(key, folder)


def ship(key: dict, folder: Path | None = None, root: Path | None = None) -> Path:
    """Copy the cache entry with ``key`` (:func:`int8_key`; made by :func:`quantise`) to where a
    shipped model is read (:func:`shipped_entry`), with the calibration's scene names rather than
    its paths. Returns the folder written."""
    src = entry_path(folder, KIND, key)
    if cached_export(key, folder, kind=KIND) is None:
        raise InputError("engine_unavailable", "no int8 model of this network in the cache to ship: make it first (int8_fidelity --save-int8)")
    dest = shipped_entry(key["network_sha256"], root)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f"{dest.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        for name in ("network.xml", "network.bin", "key.json"):
            shutil.copyfile(src / name, tmp / name)
        cal = json.loads((src / "calibration.json").read_text())
        cal["source"] = " ".join(Path(p).name for p in cal.get("source", "").split())
        (tmp / "calibration.json").write_text(json.dumps(cal, sort_keys=True))
        shutil.rmtree(dest, ignore_errors=True)
        os.replace(tmp, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dest
