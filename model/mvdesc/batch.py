"""Batch describe: descriptors of many clouds, one set of files per cloud, on an executor.

For a cloud ``NAME.<ext>`` the output folder gets, each written atomically:

* ``NAME.mvdesc.npy``: (K, D) float32 unit rows in keypoint order (what ``mvdesc describe`` of
  that one cloud writes with the same flags);
* ``NAME.mvdesc.keypoints.npy``: the (K,) int64 keypoint indices into the cloud;
* ``NAME.mvdesc.json``: what was described (cloud file, its sha256, model id, keypoint count,
  warnings), written last: a cloud is finished when it is there and matches.

and the folder's settings in :data:`SETTINGS_FILE`. A rerun with the same settings skips the
finished clouds (a cloud whose bytes or keypoints changed is described again); other settings
are refused (``out_settings_differ``). Every cloud goes through the library's one describe path
(:func:`~mvdesc.pipeline.describe_cloud`) on the executor's workers; the results are written
here, by the caller, so the workers need only read the clouds.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .executors import WorkerContext, WorkerSpec, check_executor, make_executor, worker_context
from .inference import DescribeOptions
from .io import READABLE_SUFFIXES

FORMAT = 1
SETTINGS_FILE = "mvdesc-describe.json"
SUFFIX = ".mvdesc"


@dataclass(frozen=True)
class CloudItem:
    """One cloud to describe: its file, and its keypoints (given, else ``num_keypoints`` sampled with ``seed``)."""

    path: str
    options: DescribeOptions
    keypoints: np.ndarray | None = None
    num_keypoints: int | None = None
    seed: int = 0


@dataclass
class BatchResult:
    """What a batch did: the clouds described now, those found finished, and those that
    failed (name -> (code, message))."""

    described: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, tuple[str, str]] = field(default_factory=dict)


def output_paths(out_dir: Path, name: str) -> tuple[Path, Path, Path]:
    """The descriptors, keypoints and record files of the cloud named ``name`` (its file's stem)."""
    base = Path(out_dir) / f"{name}{SUFFIX}"
    return base.with_name(base.name + ".npy"), base.with_name(base.name + ".keypoints.npy"), base.with_name(base.name + ".json")


def find_clouds(sources: Sequence[str | Path]) -> list[Path]:
    """The clouds of ``sources`` in order: a file as given; a folder's files with a readable
    suffix (:data:`~mvdesc.io.READABLE_SUFFIXES`), sorted by name, not recursing. InputError
    ``cloud_not_found`` (a source that is not there), ``no_clouds`` (none found),
    ``duplicate_output_name`` (two clouds of one stem would share their outputs)."""
    clouds: list[Path] = []
    for src in map(Path, sources):
        if src.is_dir():
            found = sorted((p for p in src.iterdir() if p.is_file() and not p.name.startswith(".")
                            and p.suffix.lower() in READABLE_SUFFIXES), key=lambda p: p.name)
            if not found:
                raise InputError("no_clouds", f"{src}: no point clouds ({', '.join(READABLE_SUFFIXES)}) in the folder")
            clouds += found
        elif src.is_file():
            clouds.append(src)
        else:
            raise InputError("cloud_not_found", f"{src}: no such file or folder")
    if not clouds:
        raise InputError("no_clouds", "no clouds given")
    by_name: dict[str, list[str]] = {}
    for p in clouds:
        by_name.setdefault(p.stem, []).append(str(p))
    dup = {k: v for k, v in by_name.items() if len(v) > 1}
    if dup:
        listed = "; ".join(f"{k}: {', '.join(v)}" for k, v in sorted(dup.items()))
        raise InputError("duplicate_output_name", f"clouds whose outputs would share a name ({listed}): describe them into separate folders")
    return clouds


def keypoint_file(keypoints_dir: Path, name: str) -> Path:
    """``NAME.npy`` or ``NAME.txt`` in ``keypoints_dir``; InputError ``keypoints_not_found``."""
    for ext in (".npy", ".txt"):
        p = Path(keypoints_dir) / f"{name}{ext}"
        if p.is_file():
            return p
    raise InputError("keypoints_not_found", f"{keypoints_dir}: no {name}.npy or {name}.txt for cloud {name}")


def describe_item(ctx: WorkerContext, item: CloudItem) -> dict:
    """One cloud described on a worker: ``descriptors``, ``keypoints``, ``warnings``,
    ``cloud_sha256``; or ``error`` ``(code, message)`` for bad input, so one bad cloud does not
    stop the others."""
    from .inference import DescribeStats
    from .io import read_cloud
    from .ops.radii import scale_warning
    from .pipeline import describe_cloud
    from .reconstruct.store import file_sha256

    try:
        sha = file_sha256(item.path)
        pc = read_cloud(item.path)
        stats = DescribeStats()
        desc, prep = describe_cloud(pc, ctx.model, item.options, keypoints=item.keypoints, num_keypoints=item.num_keypoints,
                                    seed=item.seed, progress=False, stats=stats)
        scale = scale_warning(prep.cloud.points, compiled=stats.extra.get("renderer") != "numpy")
    except InputError as exc:
        return {"error": (exc.code, exc.message)}
    except OSError as exc:
        return {"error": ("cloud_unreadable", f"{item.path}: cannot read the file ({exc.strerror})")}
    return {"descriptors": desc.astype(np.float32), "keypoints": np.asarray(prep.keypoints, dtype=np.int64),
            "warnings": prep.warnings + ([f"{item.path}: {scale}"] if scale else []), "cloud_sha256": sha}


def claim_out_dir(out_dir: Path, settings: dict, write: bool = True) -> str:
    """Check the settings in ``out_dir`` are ``settings``, else (none there, ``write``) write them
    (the folder created); their digest. InputError ``out_settings_differ`` (naming the differing
    settings), ``out_not_a_folder``."""
    from .reconstruct.store import claim_folder

    return claim_folder(out_dir, settings, SETTINGS_FILE, "descriptors",
                        "rerun with the same settings to resume, or give another --out-dir", write)


def _finished(out_dir: Path, name: str, path: Path, d: str, kp: np.ndarray | None) -> bool:
    from .reconstruct.store import array_sha256, file_sha256

    desc_p, kp_p, rec_p = output_paths(out_dir, name)
    try:
        rec = json.loads(rec_p.read_text())
    except (OSError, ValueError):
        return False
    if rec.get("settings_digest") != d or not desc_p.is_file() or not kp_p.is_file():
        return False
    if kp is not None and rec.get("keypoints_sha256") != array_sha256(kp):
        return False
    return rec.get("cloud_sha256") == file_sha256(path)


def describe_batch(
    sources: Sequence[str | Path], out_dir: str | Path, options: DescribeOptions | None = None, *,
    checkpoint: str | None = None, keypoints_dir: str | Path | None = None, num_keypoints: int | None = None, seed: int = 0,
    executor: str = "local", workers: int = 1, threads: int = 1, ray_address: str | None = None,
    log: Callable[[str], None] | None = None, progress: bool | None = None,
) -> BatchResult:
    """Describe every cloud of ``sources`` (files, folders: :func:`find_clouds`) into
    ``out_dir``: keypoints from ``keypoints_dir`` (``NAME.npy`` / ``NAME.txt`` per cloud), else
    ``num_keypoints`` (None: 1000) sampled with ``seed``. The sources, keypoint files, model and
    settings are checked before anything is written. A cloud that fails (bad file, bad keypoints)
    is listed in the result and the others are still written; finished clouds of an earlier run
    with the same settings are skipped. ``executor`` / ``workers`` / ``threads`` (per worker) /
    ``ray_address``: :func:`~mvdesc.executors.make_executor`; the outputs do not depend on them."""
    from .io import read_keypoints
    from .io.atomic import save_npy, write_text
    from .reconstruct.store import array_sha256, jsonable, versions

    say = log or (lambda _msg: None)
    opts = options or DescribeOptions()
    out_dir = Path(out_dir)
    clouds = find_clouds(sources)
    given: dict[str, np.ndarray] = {}
    if keypoints_dir is not None:
        given = {p.stem: np.asarray(read_keypoints(keypoint_file(Path(keypoints_dir), p.stem)), dtype=np.int64) for p in clouds}
    spec = WorkerSpec(checkpoint=None if checkpoint is None else str(checkpoint), engine=opts.engine, precision=opts.precision,
                      threads=threads)
    check_executor(executor, workers, spec)
    model = worker_context(spec).model
    settings = {"format": FORMAT, "model_sha256": model.sha256, "describe": opts,
                "keypoints": "given" if keypoints_dir is not None else {"num_keypoints": num_keypoints, "seed": seed},
                "versions": versions()}
    d = claim_out_dir(out_dir, settings, write=False)  # other settings refused before any worker starts
    result = BatchResult()
    items, names = [], []
    for p in clouds:
        if _finished(out_dir, p.stem, p, d, given.get(p.stem)):
            result.skipped.append(p.stem)
            continue
        names.append(p.stem)
        items.append(CloudItem(str(p), opts, given.get(p.stem), num_keypoints, seed))
    say(f"describing {len(items)} of {len(clouds)} clouds ({len(result.skipped)} finished) on {workers} {executor} worker(s)")
    if not items:
        return result
    from tqdm import tqdm

    bar = tqdm(total=len(clouds), initial=len(result.skipped), unit="cloud", leave=False,
               disable=not sys.stderr.isatty() if progress is None else not progress)
    with make_executor(executor, workers, spec, ray_address) as ex:
        claim_out_dir(out_dir, settings)  # the workers are there: the folder becomes this batch's
        for i, out in ex.imap(describe_item, items):
            name = names[i]
            bar.update(1)
            if "error" in out:
                result.failed[name] = tuple(out["error"])
                continue
            for w in out["warnings"]:
                say(f"warning: {w}")
            desc_p, kp_p, rec_p = output_paths(out_dir, name)
            save_npy(kp_p, out["keypoints"])
            save_npy(desc_p, out["descriptors"])
            record = {"cloud": items[i].path, "cloud_sha256": out["cloud_sha256"], "settings_digest": d, "model_id": model.model_id,
                      "keypoints": len(out["keypoints"]), "keypoints_sha256": array_sha256(out["keypoints"]),
                      "descriptor_dim": int(out["descriptors"].shape[1]), "warnings": out["warnings"]}
            write_text(rec_p, json.dumps(jsonable(record), indent=1, sort_keys=True))
            result.described.append(name)
    bar.close()
    order = {n: k for k, n in enumerate(names)}
    result.described.sort(key=order.__getitem__)
    result.failed = dict(sorted(result.failed.items(), key=lambda kv: order[kv[0]]))
    return result
