"""The descriptor cache: one entry per method, variant, scene and fragment, under
``CACHE_ROOT/cache/<method key>/<variant key>/<scene>/cloud_bin_<k>.npz`` (keypoints, their
coordinates in the variant frame, descriptors, the variant rotation, and JSON metadata), so an
interrupted evaluation resumes and later runs reuse what earlier ones described.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..inference import DescribeStats
from ..io import read_cloud
from ..io.atomic import save_npz
from ..threedmatch import Scene
from .config import EvalConfig
from .layout import resolve_keypoints
from .methods import Describer


@dataclass
class FragmentResult:
    """One fragment's described keypoints (K of them) under one method and variant."""

    keypoints: np.ndarray  # indices into the original fragment
    coords: np.ndarray  # (K, 3) keypoint coordinates in the variant frame
    descriptors: np.ndarray
    rotation: np.ndarray  # variant rotation (4x4)
    timing: dict


def load_entry(cache: Path, path: Path, cfg: EvalConfig) -> tuple[FragmentResult, dict] | None:
    """The cache entry of this fragment and keypoint seed, whatever its keypoint count."""
    if not cache.is_file():
        return None
    z = np.load(cache, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    if meta.get("fragment") != str(path) or meta.get("keypoint_seed") != cfg.keypoint_seed:
        return None
    return FragmentResult(z["keypoints"], z["coords"], z["descriptors"], z["rotation"], meta["timing"]), meta


def write_entry(cache: Path, res: FragmentResult, meta: dict) -> None:
    """Write a cache entry: the result's arrays and ``meta`` (JSON) in one ``.npz``."""
    cache.parent.mkdir(parents=True, exist_ok=True)
    # atomic: an interrupted run never leaves a half-written cache entry
    save_npz(cache, keypoints=res.keypoints, coords=res.coords, descriptors=res.descriptors, rotation=res.rotation,
             meta=np.array(json.dumps(meta)))


def fragment_descriptors(describer: Describer, scene: Scene, k: int, cfg: EvalConfig, out: Path) -> FragmentResult:
    """Descriptors of one fragment's keypoints, reusing the cache where it holds them.

    The cache entry (one per describer, variant and fragment) serves a run asking for the same
    keypoint count as is. Where the variant treats every keypoint alone (plain, rotated: the
    cloud does not depend on the keypoint set) it also serves a smaller count whose keypoints
    are a prefix of its own (sliced, nothing described), and a larger count whose keypoints
    extend its own: only the new keypoints are described and the entry grows (so a 1000-keypoint
    run is the first fifth of a later 5000-keypoint one). Sparse variants keep the keypoints in
    the cloud, so their entries serve only the exact request.
    """
    root = Path(cfg.cache_dir) if cfg.cache_dir else out
    cache = root / "cache" / describer.key / cfg.variant.key / scene.name / f"cloud_bin_{k}.npz"
    path = scene.fragments[k]
    found = load_entry(cache, path, cfg)
    if found is not None and found[1].get("keypoints_requested") == cfg.keypoints:
        return found[0]
    t0 = time.perf_counter()
    cloud = read_cloud(path)
    kp, kp_source = resolve_keypoints(path, len(cloud), cfg.keypoints, cfg.keypoint_seed,
                                      root / "keypoints" / scene.name / f"cloud_bin_{k}.keypts.npy")
    done: FragmentResult | None = None
    if found is not None and cfg.variant.keypoint_independent:
        old, m = found[0], min(len(found[0].keypoints), len(kp))
        if np.array_equal(old.keypoints[:m], kp[:m]):
            if len(kp) <= len(old.keypoints):  # a prefix of what is cached: slice it
                return prefix(old, len(kp))
            done = old  # the cached keypoints are a prefix of the request: describe the rest
    todo = kp if done is None else kp[len(done.keypoints):]
    # the entry's path names the variant (kind, seed), scene and fragment: its rotation is this one
    vcloud, vkp, rot = cfg.variant.apply(scene.name, k, cloud, todo)
    stats = DescribeStats()
    stats.prepare_s = time.perf_counter() - t0  # reading, variant (the describer adds its own preparation)
    desc = describer.describe(vcloud, vkp, stats)
    timing = {"prepare_s": stats.prepare_s, "render_s": stats.render_s, "network_s": stats.network_s,
              "keypoints": int(len(todo))}
    # a voxel variant may hold fewer points (or, moving the keypoints, fewer distinct cells) than
    # keypoints asked for: it describes what it has; its coords are what was described
    res = FragmentResult(todo[:len(vkp)], vcloud.points[vkp].astype(np.float64), desc.astype(np.float32), rot, timing)
    meta = {"fragment": str(path), "keypoints_requested": cfg.keypoints, "keypoint_seed": cfg.keypoint_seed,
            "keypoint_source": kp_source,
            "describer": describer.name, "variant": cfg.variant.key, "timing": timing}
    if done is not None:
        timing = {key: done.timing[key] + timing[key] for key in timing}
        res = FragmentResult(kp, np.concatenate([done.coords, res.coords]),
                             np.concatenate([done.descriptors, res.descriptors]), rot, timing)
        meta["timing"] = timing
        meta["extended_from"] = [*found[1].get("extended_from", []), int(len(done.keypoints))]
    write_entry(cache, res, meta)
    return res


def prefix(fr: FragmentResult, n: int) -> FragmentResult:
    """The fragment's first ``n`` keypoints (a subset of the same sample, same descriptors); the
    per-keypoint describing times are scaled to the ``n`` kept (reading and normals are not)."""
    if n >= len(fr.keypoints):
        return fr
    share = n / len(fr.keypoints)
    timing = {"prepare_s": fr.timing["prepare_s"], "render_s": fr.timing["render_s"] * share,
              "network_s": fr.timing["network_s"] * share, "keypoints": int(n)}
    return FragmentResult(fr.keypoints[:n], fr.coords[:n], fr.descriptors[:n], fr.rotation, timing)
