"""What a reconstruction keeps on disk between runs: each fragment's descriptors (a content-keyed
cache, as the engines' network cache is keyed) and each pair's registration (one file per pair
under the settings' digest), all written atomically so a killed run leaves whole files only."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..engines.cache import entry_path
from ..errors import InputError
from ..io.atomic import save_npz, write_text

FORMAT = 1
DESCRIPTOR_KIND = "reconstruct-descriptors"
SETTINGS_FILE = "settings.json"


def versions() -> dict[str, str]:
    """The versions of what a descriptor or a registration depends on."""
    from importlib.metadata import PackageNotFoundError, version

    from .. import __version__
    from ..engines.cache import torch_version

    out = {"mvdesc": __version__, "torch": torch_version()}
    for pkg in ("openvino", "numba", "open3d", "numpy", "scipy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "none"
    return out


def jsonable(value: Any) -> Any:
    """Dataclasses, tuples and numpy values as plain JSON values (for keys and records)."""
    if is_dataclass(value) and not isinstance(value, type):
        return jsonable(asdict(value))
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def digest(value: Any) -> str:
    """sha256 (hex) of a JSON value in canonical form."""
    return hashlib.sha256(json.dumps(jsonable(value), sort_keys=True).encode()).hexdigest()


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def array_sha256(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def descriptor_key(model_sha256: str, describe_options, cloud_sha256: str, keypoints: np.ndarray) -> dict:
    """Everything one fragment's descriptors depend on: the model's tensors, the describe
    options, the cloud file's bytes, the keypoint indices and the versions."""
    return {"format": FORMAT, "model_sha256": model_sha256, "describe": jsonable(describe_options),
            "cloud_sha256": cloud_sha256, "keypoints_sha256": array_sha256(np.asarray(keypoints, dtype=np.int64)),
            "versions": versions()}


def descriptor_path(cache_root: Path, key: dict) -> Path:
    """The cache file of ``key`` under ``cache_root`` (named by the key's digest, as the network cache's entries)."""
    entry = entry_path(Path(cache_root), DESCRIPTOR_KIND, key)
    return entry.with_name(entry.name + ".npz")


def load_descriptors(path: str | Path, key: dict | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """``(keypoints (K,) int64, descriptors (K, D) float32)`` of a cache file, or None when it is
    missing, does not read, or was written for another key."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if key is not None and json.loads(str(z["key"])) != jsonable(key):
                return None
            return z["keypoints"], z["descriptors"]
    except (OSError, ValueError, KeyError):
        return None


def save_descriptors(path: str | Path, key: dict, keypoints: np.ndarray, descriptors: np.ndarray) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    save_npz(path, keypoints=np.asarray(keypoints, dtype=np.int64), descriptors=np.asarray(descriptors, dtype=np.float32),
             key=np.array(json.dumps(jsonable(key), sort_keys=True)))


def pair_dir(out: Path, settings_digest: str) -> Path:
    return Path(out) / "pairs" / settings_digest[:16]


def pair_path(out: Path, settings_digest: str, i: int, j: int) -> Path:
    return pair_dir(out, settings_digest) / f"{i:05d}_{j:05d}.json"


def load_pair(path: str | Path) -> dict | None:
    """A finished pair's record, or None (not there, or not whole JSON)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def save_pair(path: str | Path, record: dict) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(jsonable(record), sort_keys=True))


def claim_out(out: Path, settings: dict) -> str:
    """Make ``out`` this job's folder: write its settings (and their digest) there, or, when the
    folder holds a job already, check it is this one. InputError ``out_settings_differ`` when an
    earlier run with other settings wrote there, ``out_not_a_folder`` when ``out`` is a file.
    Returns the settings' digest."""
    return claim_folder(Path(out), settings, SETTINGS_FILE, "a reconstruction",
                        "resume it with the same settings, or give a new --out folder")


def claim_folder(out: Path, settings: dict, settings_file: str, holds: str, hint: str, write: bool = True) -> str:
    """The one rule of a resumable output folder: the settings' digest, after checking that the
    ``settings_file`` in ``out`` (when there) records these settings, else InputError
    ``out_settings_differ`` naming the differing ones (the message says the folder holds ``holds``
    and ends with ``hint``), ``out_not_a_folder`` when ``out`` is a file. With ``write`` and no
    settings there yet, the folder is created and the settings written (atomically)."""
    d = digest(settings)
    if out.exists() and not out.is_dir():
        raise InputError("out_not_a_folder", f"{out}: exists and is not a folder")
    path = out / settings_file
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("digest") != d:
            before = old.get("settings", {})
            changed = sorted(k for k in set(settings) | set(before) if jsonable(settings.get(k)) != before.get(k))
            raise InputError("out_settings_differ", (
                f"{out} holds {holds} made with other settings (differing: {', '.join(changed) or 'format'}); {hint}"))
        return d
    if write:
        out.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps({"digest": d, "settings": jsonable(settings)}, indent=1, sort_keys=True))
    return d
    out.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps({"digest": d, "settings": jsonable(settings)}, indent=1, sort_keys=True))
    return d
