"""The evaluation loop: descriptors per fragment (cached, resumable), then metrics per pair,
per scene and on average, for every method on the same keypoints.

Registration uses the one registration path (:func:`mvdesc.registration.register`: mutual
matches + Open3D RANSAC on the keypoints) with source = fragment j, target = fragment i.
"""

from __future__ import annotations

import json
import multiprocessing
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..cloud import read_cloud
from ..inference import DescribeStats
from ..registration import RansacOptions, mutual_matches, register
from . import metrics as M
from .layout import Scene, find_scenes, resolve_keypoints
from .methods import Describer
from .variants import Variant


@dataclass
class EvalConfig:
    benchmark: str = "custom"
    keypoints: int | None = None  # first N of a keypoint file, or N sampled (default 5000)
    variant: Variant = field(default_factory=Variant)
    ransac_iterations: int = 50_000
    ransac_seed: int = 0
    keypoint_seed: int = 0
    tau1: float = M.TAU1
    gt_root: str | None = None
    scenes: list[str] | None = None
    # sample-size curve: also evaluate the first n keypoints of each fragment for every n here
    # (descriptors are computed once, for all keypoints, and sliced)
    sample_sizes: list[int] | None = None
    cache_dir: str | None = None  # descriptor cache root (default: the output folder); share it between runs
    fragments: list[int] | None = None  # only these fragment numbers (default: all present)
    # pair evaluations (matching, RANSAC) in this many worker processes; every RANSAC call is
    # seeded and single-threaded, so the results do not depend on it
    jobs: int = 1

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ValueError("jobs must be at least 1")


class NoEvaluablePairs(FileNotFoundError):
    """No ground-truth pair has both its fragments present (or selected by ``fragments``)."""


@dataclass
class FragmentResult:
    keypoints: np.ndarray  # indices into the original fragment
    coords: np.ndarray  # (K, 3) keypoint coordinates in the variant frame
    descriptors: np.ndarray
    rotation: np.ndarray  # variant rotation (4x4)
    timing: dict


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _load_cached(cache: Path, path: Path, cfg: EvalConfig) -> tuple[FragmentResult, dict] | None:
    """The cache entry of this fragment and keypoint seed, whatever its keypoint count."""
    if not cache.is_file():
        return None
    z = np.load(cache, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    if meta.get("fragment") != str(path) or meta.get("keypoint_seed") != cfg.keypoint_seed:
        return None
    return FragmentResult(z["keypoints"], z["coords"], z["descriptors"], z["rotation"], meta["timing"]), meta


def _write_cache(cache: Path, res: FragmentResult, meta: dict) -> None:
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".tmp.npz")
    np.savez(tmp, keypoints=res.keypoints, coords=res.coords, descriptors=res.descriptors, rotation=res.rotation,
             meta=np.array(json.dumps(meta)))
    tmp.replace(cache)  # atomic: an interrupted run never leaves a half-written cache entry


def _fragment(describer: Describer, scene: Scene, k: int, cfg: EvalConfig, out: Path) -> FragmentResult:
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
    found = _load_cached(cache, path, cfg)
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
                return _prefix(old, len(kp))
            done = old  # the cached keypoints are a prefix of the request: describe the rest
    todo = kp if done is None else kp[len(done.keypoints):]
    # the entry's path names the variant (kind, seed), scene and fragment: its rotation is this one
    vcloud, vkp, rot = cfg.variant.apply(scene.name, k, cloud, todo)
    stats = DescribeStats()
    stats.prepare_s = time.perf_counter() - t0  # reading, variant (the describer adds its own preparation)
    desc = describer.describe(vcloud, vkp, stats)
    timing = {"prepare_s": stats.prepare_s, "render_s": stats.render_s, "network_s": stats.network_s,
              "keypoints": int(len(todo))}
    # a voxel variant may hold fewer points than keypoints asked for: it describes what it has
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
    _write_cache(cache, res, meta)
    return res


def _prefix(fr: FragmentResult, n: int) -> FragmentResult:
    """The fragment's first ``n`` keypoints (a subset of the same sample, same descriptors); the
    per-keypoint describing times are scaled to the ``n`` kept (reading and normals are not)."""
    if n >= len(fr.keypoints):
        return fr
    share = n / len(fr.keypoints)
    timing = {"prepare_s": fr.timing["prepare_s"], "render_s": fr.timing["render_s"] * share,
              "network_s": fr.timing["network_s"] * share, "keypoints": int(n)}
    return FragmentResult(fr.keypoints[:n], fr.coords[:n], fr.descriptors[:n], fr.rotation, timing)


@dataclass(frozen=True)
class PairJob:
    """Everything one pair's evaluation needs (picklable, for the worker processes): the
    ground truth ``truth`` (4, 4) maps fragment ``j`` into fragment ``i``; ``info`` (6, 6) is its
    gt.info matrix or None."""

    scene: str
    i: int
    j: int
    truth: np.ndarray
    info: np.ndarray | None
    fi: FragmentResult
    fj: FragmentResult
    tau1: float
    ransac_iterations: int
    ransac_seed: int


def _job(scene: Scene, i: int, j: int, fi: FragmentResult, fj: FragmentResult, cfg: EvalConfig) -> PairJob:
    return PairJob(scene.name, i, j, scene.gt[(i, j)], scene.info.get((i, j)), fi, fj, cfg.tau1,
                   cfg.ransac_iterations, cfg.ransac_seed)


def evaluate_pair(job: PairJob) -> dict:
    """Matches, inliers and registration of one pair (source = fragment j, target = i)."""
    fi, fj, truth = job.fi, job.fj, job.truth
    # the same transform between the variant frames: T' = R_i T R_j^-1
    truth_v = fi.rotation @ truth @ np.linalg.inv(fj.rotation)
    matches = mutual_matches(fj.descriptors, fi.descriptors)  # source = j, target = i
    inl = M.match_inliers(fj.coords, fi.coords, matches, truth_v, job.tau1)
    opts = RansacOptions(max_iterations=job.ransac_iterations, seed=job.ransac_seed)
    # the protocol's path: RANSAC alone on the keypoints, judged by its error (no ICP, no success rule);
    # a failed registration (fewer than 4 RANSAC inliers: the identity) counts as a failure
    reg = register(fj.coords, fi.coords, fj.descriptors, fi.descriptors, opts, rule=None)
    estimate = np.linalg.inv(fi.rotation) @ reg.transformation @ fj.rotation  # back to the original frames
    ok, rule, value = M.registration_success(estimate, truth, job.info)
    return {
        "scene": job.scene, "i": job.i, "j": job.j, "matches": int(len(matches)), "correct": int(inl.sum()),
        "inlier_ratio": M.inlier_ratio(inl), "registration_pair": M.is_registration_pair(job.i, job.j),
        "success": bool(ok), "success_rule": rule, "error_value": value,
        "registration_ok": bool(reg.success), "registration_reason": reg.reason,
        "rotation_error_deg": M.rotation_error_deg(estimate, truth),
        "translation_error_m": M.translation_error(estimate, truth), "estimate": estimate.tolist(),
    }


def _run_pairs(jobs: list[PairJob], pool: Executor | None) -> list[dict]:
    """:func:`evaluate_pair` of every job, in order (in ``pool``'s workers when given)."""
    if pool is None or len(jobs) < 2:
        return [evaluate_pair(job) for job in jobs]
    return list(pool.map(evaluate_pair, jobs))


def _summary(pairs: list[dict]) -> dict:
    ratios = [p["inlier_ratio"] for p in pairs]
    reg_pairs = [p for p in pairs if p["registration_pair"] and p["success_rule"] == "gt.info"]
    good = [p for p in reg_pairs if p["success"]]
    return {
        # rotation / translation errors of the registration pairs: mean over the successful ones
        # (as Predator / GeoTransformer report RRE / RTE) and median over all of them
        "rre_deg_successful": float(np.mean([p["rotation_error_deg"] for p in good])) if good else None,
        "rte_m_successful": float(np.mean([p["translation_error_m"] for p in good])) if good else None,
        "rre_deg_median": float(np.median([p["rotation_error_deg"] for p in reg_pairs])) if reg_pairs else None,
        "rte_m_median": float(np.median([p["translation_error_m"] for p in reg_pairs])) if reg_pairs else None,
        "pairs": len(pairs),
        "fmr_0.05": M.feature_match_recall(ratios, 0.05),
        "fmr_0.2": M.feature_match_recall(ratios, 0.2),
        "inlier_ratio": float(np.mean(ratios)) if ratios else float("nan"),
        "correct": float(np.mean([p["correct"] for p in pairs])) if pairs else float("nan"),
        "matches": float(np.mean([p["matches"] for p in pairs])) if pairs else float("nan"),
        "registration_recall": float(np.mean([p["success"] for p in reg_pairs])) if reg_pairs else None,
        "registration_pairs": len(reg_pairs),
        "success_all_pairs": float(np.mean([p["success"] for p in pairs])) if pairs else float("nan"),
        "success_rules": sorted({p["success_rule"] for p in pairs}),
        "curve": M.recall_curve(ratios),
    }


def _mean_over_scenes(per_scene: dict[str, dict]) -> dict:
    keys = ("fmr_0.05", "fmr_0.2", "inlier_ratio", "correct", "matches", "success_all_pairs")
    out = {k: float(np.nanmean([s[k] for s in per_scene.values()])) for k in keys}
    rr = [s["registration_recall"] for s in per_scene.values() if s["registration_recall"] is not None]
    out["registration_recall"] = float(np.mean(rr)) if rr else None
    for key in ("rre_deg_successful", "rte_m_successful", "rre_deg_median", "rte_m_median"):
        vals = [s[key] for s in per_scene.values() if s.get(key) is not None]
        out[key] = float(np.mean(vals)) if vals else None
    out["registration_pairs"] = int(sum(s["registration_pairs"] for s in per_scene.values()))
    out["pairs"] = int(sum(s["pairs"] for s in per_scene.values()))
    out["curve"] = [float(v) for v in np.nanmean([s["curve"] for s in per_scene.values()], axis=0)]
    return out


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
    results = {"benchmark": cfg.benchmark, "root": str(root), "config": _config_dict(cfg), "methods": {},
               "skipped_pairs": skipped}
    # spawned (not forked) workers: the parent holds torch / OpenVINO / numba thread pools
    pool = (ProcessPoolExecutor(cfg.jobs, mp_context=multiprocessing.get_context("spawn"))
            if cfg.jobs > 1 else None)
    try:
        for d in describers:
            _evaluate_method(d, scenes, plan, cfg, out, pool, results)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def _evaluate_method(d: Describer, scenes: list[Scene], plan: dict, cfg: EvalConfig, out: Path,
                     pool: Executor | None, results: dict) -> None:
    """One describer over every scene's evaluable pairs (and the sample-size curve), into
    ``results["methods"][d.name]``."""
    pair_rows, per_scene, timing = [], {}, {"prepare_s": 0.0, "render_s": 0.0, "network_s": 0.0, "keypoints": 0}
    sizes = sorted(set(cfg.sample_sizes or []))
    curve_rows: dict[int, list[dict]] = {n: [] for n in sizes}
    curve_scenes: dict[int, dict] = {n: {} for n in sizes}
    for sc in scenes:
        needed = sorted({k for p in plan[sc.name] for k in p})
        frags = {}
        for k in needed:
            frags[k] = _fragment(d, sc, k, cfg, out)
            for key in timing:
                timing[key] += frags[k].timing[key]
        # every pair of the full run and of each smaller sample size, evaluated in one batch
        batches = {None: [_job(sc, i, j, frags[i], frags[j], cfg) for i, j in plan[sc.name]]}
        for n in sizes:
            if not all(len(f.keypoints) <= n for f in frags.values()):
                sub = {k: _prefix(f, n) for k, f in frags.items()}
                batches[n] = [_job(sc, i, j, sub[i], sub[j], cfg) for i, j in plan[sc.name]]
        flat = [job for batch in batches.values() for job in batch]
        t0 = time.perf_counter()
        done = iter(_run_pairs(flat, pool))
        evaluated = {n: [next(done) for _ in batch] for n, batch in batches.items()}
        if flat:
            log(f"  {d.name} / {sc.name}: {len(flat)} pair evaluations in {time.perf_counter() - t0:.0f} s"
                f" ({cfg.jobs} process{'es' if cfg.jobs > 1 else ''})")
        rows = evaluated[None]
        if rows:
            per_scene[sc.name] = _summary(rows)
            pair_rows += rows
            log(f"  {d.name} / {sc.name}: FMR@0.05 {per_scene[sc.name]['fmr_0.05']:.3f}, "
                f"IR {per_scene[sc.name]['inlier_ratio']:.3f}")
        for n in sizes:
            # where the prefix is every keypoint, the pairs just evaluated (RANSAC is seeded)
            rows_n = evaluated.get(n, rows)
            if rows_n:
                curve_scenes[n][sc.name] = _summary(rows_n)
                curve_rows[n] += rows_n
    n = max(timing["keypoints"], 1)
    results["methods"][d.name] = {
        "key": d.key, "scenes": per_scene, "average": _mean_over_scenes(per_scene), "pairs": pair_rows,
        "ms_per_keypoint": {"prepare": 1000 * timing["prepare_s"] / n, "render": 1000 * timing["render_s"] / n,
                            "network": 1000 * timing["network_s"] / n,
                            "total": 1000 * sum(timing[k] for k in ("prepare_s", "render_s", "network_s")) / n},
        "keypoints_described": timing["keypoints"],
    }
    if sizes:
        keep = ("scene", "i", "j", "matches", "correct", "inlier_ratio", "registration_pair", "success",
                "error_value", "rotation_error_deg", "translation_error_m")
        results["methods"][d.name]["sample_sizes"] = {
            str(n): {"average": _mean_over_scenes(curve_scenes[n]), "scenes": curve_scenes[n],
                     "pairs": [{k: r[k] for k in keep} for r in curve_rows[n]]}
            for n in sizes if curve_scenes[n]}


def _config_dict(cfg: EvalConfig) -> dict:
    d = asdict(cfg)
    d["variant"] = cfg.variant.key
    d["tau2"] = list(M.TAU2)
    d["fmr_rule"] = "inlier ratio > tau2 (strict), mutual nearest neighbours"
    d["registration"] = ("RANSAC on mutual matches of the keypoints (distance 0.05 m, ransac_n 3, confidence 0.999); "
                         "recall over non-consecutive pairs with gt.info: eps <= 0.04; without gt.info: "
                         "rotation < 15 deg and translation < 0.3 m")
    return d
