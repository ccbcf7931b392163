"""The evaluation loop: descriptors per fragment (cached, resumable: :mod:`.cache`), then every
pair's matches and registration (:mod:`.pairs`, optionally in worker processes), aggregated per
scene and on average (:mod:`.metrics`), for every method on the same keypoints.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

from ..log import log
from ..threedmatch import Scene, find_scenes
from .cache import fragment_descriptors, prefix
from .config import EvalConfig, config_dict
from .methods import Describer
from .metrics import compute_ms_per_keypoint, compute_sample_size, compute_scene_mean, compute_summary
from .pairs import make_job, run_pairs


class NoEvaluablePairs(FileNotFoundError):
    """No ground-truth pair has both its fragments present (or selected by ``fragments``)."""


def evaluate(root: str | Path, describers: list[Describer], cfg: EvalConfig, out: str | Path) -> dict:
    """Run every describer on every evaluable pair under ``root``; returns the results dict
    (also written to ``out/results.json``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenes = find_scenes(root, cfg.gt_root, cfg.scenes)
    if cfg.fragments is not None:
        for sc in scenes:
            sc.fragments = {k: v for k, v in sc.fragments.items() if k in set(cfg.fragments)}
    plan, skipped = {}, {}
    for sc in scenes:
        ok, miss = sc.pairs()
        plan[sc.name] = ok
        if miss:
            skipped[sc.name] = [list(p) for p in miss]
        log(f"{sc.name}: {len(sc.fragments)} fragments, {len(ok)} of {len(sc.gt)} gt pairs evaluable"
            + (f", {len(miss)} skipped (missing fragments)" if miss else "") + f"; ground truth from {sc.gt_source}")
    if not any(plan.values()):
        raise NoEvaluablePairs("no gt.log pair has both fragments present")
    results = {"benchmark": cfg.benchmark, "root": str(root), "config": config_dict(cfg), "methods": {},
               "skipped_pairs": skipped}
    # spawned (not forked) workers: the parent holds torch / OpenVINO / numba thread pools
    pool = (ProcessPoolExecutor(cfg.jobs, mp_context=multiprocessing.get_context("spawn"))
            if cfg.jobs > 1 else None)
    try:
        for d in describers:
            results["methods"][d.name] = _evaluate_method(d, scenes, plan, cfg, out, pool)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def _evaluate_method(d: Describer, scenes: list[Scene], plan: dict, cfg: EvalConfig, out: Path,
                     pool: Executor | None) -> dict:
    """One describer over every scene's evaluable pairs (and the sample-size curve): its entry
    of ``results["methods"]`` (pair rows, per-scene summaries, their average, timing)."""
    pair_rows, per_scene, timing = [], {}, {"prepare_s": 0.0, "render_s": 0.0, "network_s": 0.0, "keypoints": 0}
    sizes = sorted(set(cfg.sample_sizes or []))
    curve_rows: dict[int, list[dict]] = {n: [] for n in sizes}
    curve_scenes: dict[int, dict] = {n: {} for n in sizes}
    for sc in scenes:
        needed = sorted({k for p in plan[sc.name] for k in p})
        frags = {}
        for k in needed:
            frags[k] = fragment_descriptors(d, sc, k, cfg, out)
            for key in timing:
                timing[key] += frags[k].timing[key]
        # every pair of the full run and of each smaller sample size, evaluated in one batch
        batches = {None: [make_job(sc, i, j, frags[i], frags[j], cfg) for i, j in plan[sc.name]]}
        for n in sizes:
            if not all(len(f.keypoints) <= n for f in frags.values()):
                sub = {k: prefix(f, n) for k, f in frags.items()}
                batches[n] = [make_job(sc, i, j, sub[i], sub[j], cfg) for i, j in plan[sc.name]]
        flat = [job for batch in batches.values() for job in batch]
        t0 = time.perf_counter()
        done = iter(run_pairs(flat, pool))
        evaluated = {n: [next(done) for _ in batch] for n, batch in batches.items()}
        if flat:
            log(f"  {d.name} / {sc.name}: {len(flat)} pair evaluations in {time.perf_counter() - t0:.0f} s"
                f" ({cfg.jobs} process{'es' if cfg.jobs > 1 else ''})")
        rows = evaluated[None]
        if rows:
            per_scene[sc.name] = compute_summary(rows)
            pair_rows += rows
            log(f"  {d.name} / {sc.name}: FMR@0.05 {per_scene[sc.name]['fmr_0.05']:.3f}, "
                f"IR {per_scene[sc.name]['inlier_ratio']:.3f}")
        for n in sizes:
            # where the prefix is every keypoint, the pairs just evaluated (RANSAC is seeded)
            rows_n = evaluated.get(n, rows)
            if rows_n:
                curve_scenes[n][sc.name] = compute_summary(rows_n)
                curve_rows[n] += rows_n
    method = {"key": d.key, "scenes": per_scene, "average": compute_scene_mean(per_scene), "pairs": pair_rows,
              "ms_per_keypoint": compute_ms_per_keypoint(timing), "keypoints_described": timing["keypoints"]}
    if sizes:
        method["sample_sizes"] = {str(n): compute_sample_size(curve_scenes[n], curve_rows[n]) for n in sizes
                                  if curve_scenes[n]}
    return method
