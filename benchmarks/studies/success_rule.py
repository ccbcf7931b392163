"""When is a registration a registration? The success rule (mvdesc.registration.SuccessRule)
measured on every pair of a benchmark, at several keypoint counts, plain and rotated.

For each pair (source = fragment j, target = i) and each keypoint count n (the first n of the
evaluation's cached keypoints and descriptors, so the keypoints are the benchmark's own), the
one registration path runs twice, with the estimator and candidates of ``--estimator`` /
``--candidates``: the estimator's pose alone (path ``ransac``, named for the protocol's path) and
the default ``register`` (the estimator + ICP on the canonical samples). Each candidate
transform's error against the ground truth and the evidence the rule weighs (keypoint inliers,
what random matches would give, cloud overlap, free space, and how far ICP moves the estimator's
pose: on the unrefined path ICP runs as a check and its pose is not returned) are recorded. The
"today" columns are the rule without SuccessRule, the estimator's consensus alone (at least 4
inliers); a pose is wrong when it is off by more than 15 degrees or 30 cm.

Reads the descriptor cache that ``mvdesc eval`` / ``python -m benchmarks.redkitchen_benchmark`` wrote
(``--cache OUT`` of that run, ``--key`` the describer's cache key), so nothing is described here.

    python -m benchmarks.studies.success_rule --root /work/redkitchen-fused --gt-root ../shared/data/3dmatch/benchmarks \\
        --cache /work/rk-ours --key <describer key> --out benchmarks/results/success_rule.json

Prints, per rule setting, the wrong poses reported as success and the correct successes lost,
and writes every row to JSON.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import print_table, write_json
from mvdesc.evaluation.variants import Variant
from mvdesc.io import read_cloud
from mvdesc.protocol import is_registration_pair, registration_success
from mvdesc.registration import (
    IcpOptions,
    RansacOptions,
    SuccessRule,
    icp_verdict,
    register,
    rotation_error_deg,
    rule_failure,
    translation_error,
)
from mvdesc.threedmatch import find_scenes

WRONG_DEG, WRONG_M = 15.0, 0.30
# the bounds on how far ICP may move an unrefined pose (degrees, metres; None: not asked)
REFINEMENT_GRID = ((None, None), (5.0, 0.15), (8.0, 0.20), (10.0, 0.20), (10.0, 0.25), (10.0, 0.30), (15.0, 0.20),
                   (15.0, 0.25), (15.0, 0.30), (15.0, 0.40), (20.0, 0.30), (None, 0.30), (15.0, None))


def candidate(reg) -> np.ndarray | None:
    """The transform the registration found before its success verdict (None: RANSAC gave none)."""
    if reg.icp is not None and reg.icp.get("accepted"):
        return np.array(reg.icp["keypoints"]["transformation"])
    return None if reg.estimate_fit is None else reg.estimate_fit.transformation


def pair_rows(scene, i: int, j: int, variant: Variant, cache: Path, sizes: list[int], clouds: dict,
              opts: RansacOptions = RansacOptions(), paths: tuple[str, ...] = ("ransac", "default")) -> list[dict]:
    """One row per keypoint count and path of ``paths`` (``ransac``: the estimator's pose alone,
    whatever ``opts.estimator`` is; ``default``: with ICP)."""
    zi = np.load(cache / variant.key / scene.name / f"cloud_bin_{i}.npz")
    zj = np.load(cache / variant.key / scene.name / f"cloud_bin_{j}.npz")
    truth_v = zi["rotation"] @ scene.gt[(i, j)] @ np.linalg.inv(zj["rotation"])
    info = scene.info.get((i, j)) if is_registration_pair(i, j) else None
    rows = []
    for n in sizes:
        for path, icp in [(p, c) for p, c in (("ransac", None), ("default", IcpOptions())) if p in paths]:
            reg = register(zj["coords"][:n], zi["coords"][:n], zj["descriptors"][:n], zi["descriptors"][:n],
                           opts, icp, source_cloud=clouds[j], target_cloud=clouds[i], rule=None)
            t = candidate(reg)
            row = {"scene": scene.name, "i": i, "j": j, "variant": variant.kind, "keypoints": n, "path": path,
                   "ransac_reason": reg.reason, "evidence": reg.evidence, "confidence": reg.confidence}
            if t is not None:
                row.update(rotation_error_deg=rotation_error_deg(t, truth_v), translation_error_m=translation_error(t, truth_v))
                row["correct"] = bool(row["rotation_error_deg"] <= WRONG_DEG and row["translation_error_m"] <= WRONG_M)
                if info is not None:  # the benchmark's rule, in the fragments' own frames (the pose before the verdict)
                    estimate = np.linalg.inv(zi["rotation"]) @ t @ zj["rotation"]
                    row["rr_candidate"] = bool(registration_success(estimate, scene.gt[(i, j)], info)[0])
            if reg.icp is not None and reg.estimate_fit is not None:  # the ICP stage, for icp_verdict_table
                row["icp_cloud"], row["icp_reason"] = reg.icp["cloud"], reg.icp["reason"]
                for stage, tr in (("ransac", reg.estimate_fit.transformation),
                                  ("icp", reg.icp["keypoints"]["transformation"] if reg.icp["keypoints"] else None)):
                    if tr is not None:
                        row[f"{stage}_error"] = [rotation_error_deg(np.array(tr), truth_v),
                                                 translation_error(np.array(tr), truth_v)]
            rows.append(row)
    return rows


def judge(rows: list[dict], rule: SuccessRule | None) -> dict:
    """Wrong poses reported as success, and correct poses reported as success, under ``rule``
    (None: RANSAC's consensus alone, the "today" columns)."""
    wrong = right = 0
    for r in rows:
        if r["ransac_reason"] is not None:  # no candidate, or RANSAC's consensus below min_inliers
            continue
        ok = rule is None or rule_failure(rule, r["evidence"]) is None
        if ok:
            wrong += not r["correct"]
            right += r["correct"]
    return {"wrong_success": wrong, "correct_success": right}


def recall_table(rows: list[dict], rule: SuccessRule) -> list[dict]:
    """Registration recall by the benchmark's rule (gt.info, non-consecutive pairs) per benchmark,
    variant, keypoint count and path: ``candidate`` counts the pose before the verdict (the
    estimator-alone protocol's figure on the ``ransac`` path), ``reported`` only the poses the
    path also reports as found under ``rule`` (what a user of ``register`` gets)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if "rr_candidate" in r:
            groups.setdefault((r["benchmark"], r["variant"], r["keypoints"], r["path"]), []).append(r)
    out = []
    for key, rs in sorted(groups.items()):
        cand = sum(r["rr_candidate"] for r in rs)
        rep = sum(r["rr_candidate"] and r["ransac_reason"] is None and rule_failure(rule, r["evidence"]) is None for r in rs)
        out.append({"benchmark": key[0], "variant": key[1], "keypoints": key[2], "path": key[3], "pairs": len(rs),
                    "RR candidate %": round(100 * cand / len(rs), 1), "RR reported %": round(100 * rep / len(rs), 1),
                    "registered (reported)": rep})
    return out


def evidence_spread(rows: list[dict]) -> list[dict]:
    """Per path, the spread of the free-space share and the overlap of correct and of wrong
    candidate poses (those with a RANSAC consensus), to read a threshold from."""
    out = []
    for path in sorted({r["path"] for r in rows}):
        for label, want in (("correct", True), ("wrong", False)):
            ev = [r["evidence"] for r in rows if r["path"] == path and r["ransac_reason"] is None
                  and r.get("correct") is want and r["evidence"].get("free_space") is not None]
            if not ev:
                continue
            fs = np.array([e["free_space"] for e in ev])
            ov = np.array([e["overlap"] for e in ev])
            out.append({"path": path, "poses": label, "count": len(ev), "free space p50": round(float(np.median(fs)), 3),
                        "p95": round(float(np.percentile(fs, 95)), 3), "max": round(float(fs.max()), 3),
                        "min": round(float(fs.min()), 3), "overlap p5": round(float(np.percentile(ov, 5)), 3),
                        "p50": round(float(np.median(ov)), 3)})
    return out


def refinement_table(rows: list[dict]) -> list[dict]:
    """Per path, the wrong poses reported as success and the correct ones kept under the default
    rule with each bound of :data:`REFINEMENT_GRID` on how far ICP may move an unrefined pose."""
    out = []
    for path in sorted({r["path"] for r in rows}):
        rs = [r for r in rows if r["path"] == path]
        base = judge(rs, None)["correct_success"]
        for deg, m in REFINEMENT_GRID:
            j = judge(rs, SuccessRule(max_refinement_deg=deg, max_refinement_m=m))
            out.append({"path": path, "max_refinement_deg": deg, "max_refinement_m": m,
                        "wrong as success": j["wrong_success"], "correct kept": j["correct_success"],
                        "of": base, "correct lost %": round(100 * (1 - j["correct_success"] / max(1, base)), 2)})
    return out


# Keep-or-reject rules for an ICP result weighed against each other (icp_verdict_table): the
# library's (mvdesc.registration.icp_verdict), the rule before it (the fitness at the RANSAC
# distance alone, a drop of at most 0.005 with a smaller RMSE), and the fit at the last ICP
# scale's distance (the one it converged at) not lower, with the fitness at the RANSAC distance
# allowed to drop by at most the given share (the library's is ICP_COARSE_SLACK of these).
VERDICTS = [("library", "library"), ("5 cm only, drop <= 0.005 (before)", "before")] + [
    (f"fine, coarse drop <= {d:g}", d) for d in (0.005, 0.01, 0.02, 0.05, 1.0)]


def keeps(cloud: dict, rule) -> bool:
    """Whether a verdict of :data:`VERDICTS` keeps an ICP result with :func:`icp_refine`'s ``cloud``
    (its transform passed the finite and rigid checks: it has a pose error)."""
    if rule == "library":
        return icp_verdict(np.eye(4), cloud) is None
    if rule != "before":  # the library's rule with another slack at the RANSAC distance
        return icp_verdict(np.eye(4), cloud, coarse_slack=rule) is None
    before, after = cloud["before"], cloud["after"]
    tol = 1e-9
    drop = before["fitness"] - after["fitness"]
    return after["fitness"] > 0 and not (
        drop > 0.005 + tol or (drop > tol and after["inlier_rmse"] >= before["inlier_rmse"])
        or (abs(drop) <= tol and after["inlier_rmse"] > before["inlier_rmse"] + tol))


def icp_verdict_table(rows: list[dict], better_deg: float = 0.25, better_m: float = 0.005) -> list[dict]:
    """Per keep-or-reject rule, on the default path's pairs where both RANSAC's and ICP's poses are
    known: how often it keeps a refinement that made the pose worse (by more than ``better_deg``
    or ``better_m``), rejects one that made it better (as much, and no worse in the other
    measure), and the returned pose's error among pairs whose RANSAC pose is right (15 degrees,
    30 cm): median and 90th percentile."""
    rs = [r for r in rows if r["path"] == "default" and "ransac_error" in r and "icp_error" in r]
    out = []
    for name, drop in VERDICTS:
        kept_worse = rejected_better = kept = 0
        errs = []
        for r in rs:
            (ra, rt), (ia, it) = r["ransac_error"], r["icp_error"]
            keep = keeps(r["icp_cloud"], drop)
            kept += keep
            worse = ia > ra + better_deg or it > rt + better_m
            better = (ia < ra - better_deg and it <= rt + better_m) or (it < rt - better_m and ia <= ra + better_deg)
            kept_worse += keep and worse
            rejected_better += (not keep) and better
            if ra <= WRONG_DEG and rt <= WRONG_M:
                errs.append((ia, it) if keep else (ra, rt))
        e = np.array(errs) if errs else np.zeros((0, 2))
        q = (lambda c, p: round(float(np.percentile(e[:, c], p)), 3) if len(e) else None)
        out.append({"verdict": name, "pairs": len(rs), "kept": kept, "kept, pose worse": kept_worse,
                    "rejected, pose better": rejected_better, "right poses": len(e), "deg p50": q(0, 50),
                    "deg p90": q(0, 90), "cm p50": None if not len(e) else round(100 * q(1, 50), 2),
                    "cm p90": None if not len(e) else round(100 * q(1, 90), 2)})
    return out


def compute_rows(args) -> list[dict]:
    cache = Path(args.cache) / "cache" / args.key
    if not cache.is_dir():  # a wrong key would otherwise give an empty table
        keys = sorted(p.name for p in cache.parent.glob("*"))  # empty when the folder is missing
        print(f"error: no descriptor cache {args.key!r} under --cache; there: {', '.join(keys) or 'none'}", file=sys.stderr)
        sys.exit(2)
    sizes = [int(v) for v in args.sizes.split(",")]
    opts = RansacOptions(seed=0, estimator=args.estimator, candidates=args.candidates, verify=args.verify)
    rows: list[dict] = []
    gt_roots = [Path(args.gt_root) / b for b in args.benchmarks.split(",")] if args.gt_root else [None]
    for kind in args.variants.split(","):
        variant = Variant(kind, seed=args.seed) if kind != "plain" else Variant()
        for gt_root in gt_roots:
            bench = gt_root.name if gt_root else "custom"
            for scene in find_scenes(args.root, str(gt_root) if gt_root else None,
                                     args.scenes.split(",") if args.scenes else None):
                if not (cache / variant.key / scene.name).is_dir():
                    continue
                pairs, _ = scene.pairs()
                needed = sorted({k for p in pairs for k in p})
                clouds = {}
                for k in needed:
                    pc = read_cloud(scene.fragments[k])
                    clouds[k] = variant.apply(scene.name, k, pc, np.zeros(0, dtype=np.int64))[0].points
                for i, j in pairs:
                    if not (cache / variant.key / scene.name / f"cloud_bin_{i}.npz").is_file():
                        continue
                    for r in pair_rows(scene, i, j, variant, cache, sizes, clouds, opts, tuple(args.paths.split(","))):
                        r["benchmark"] = bench
                        rows.append(r)
                print(f"{bench} {kind} {scene.name}: {len(pairs)} pairs, {len(rows)} rows so far", file=sys.stderr)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", help="fragments root (one folder per scene)")
    ap.add_argument("--gt-root", default=None, help="gt.log / gt.info root when not beside the fragments")
    ap.add_argument("--benchmarks", default="3DMatch,3DLoMatch", help="subfolders of --gt-root to take pairs from")
    ap.add_argument("--cache", help="the evaluation's output folder (holds cache/<key>/...)")
    ap.add_argument("--key", help="the describer's cache key (a folder name under CACHE/cache)")
    ap.add_argument("--variants", default="plain,rotated")
    ap.add_argument("--scenes", default=None, help="comma-separated scene names (default: every scene with a cache)")
    ap.add_argument("--sizes", default="100,250,1000")
    ap.add_argument("--seed", type=int, default=0, help="the evaluation's seed (variants)")
    ap.add_argument("--rows", default=None, help="judge the rows of an earlier run's JSON (its --out) instead of "
                                                 "registering again: the rules' tables from the same registrations")
    ap.add_argument("--estimator", default="sc2", choices=("sc2", "ransac"), help="the registration's estimator")
    ap.add_argument("--candidates", default="both", choices=("both", "mutual"), help="the estimator's candidates")
    ap.add_argument("--verify", type=int, default=RansacOptions.verify, help="RansacOptions.verify: the estimator's "
                    "distinct hypotheses scored on the clouds (default: register's)")
    ap.add_argument("--paths", default="ransac,default", help="the paths registered: ransac (the estimator alone), default")
    ap.add_argument("--out", default="benchmarks/results/success_rule.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.rows:
        rows = json.loads(Path(args.rows).read_text())["rows"]
    elif args.root and args.cache and args.key:
        rows = compute_rows(args)
    else:
        ap.error("give --root, --cache and --key, or --rows")
    groups = {}
    for r in rows:
        groups.setdefault((r["benchmark"], r["variant"], r["keypoints"], r["path"]), []).append(r)
    settings = [SuccessRule(*v, *ref) for *v, ref in itertools.product(
        (1, 2, 3, 4, 6), (0.0, 2.0, 5.0), (0.0, 0.1, 0.2), (None, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3), REFINEMENT_GRID)]
    default = SuccessRule()
    table, grid = [], []
    for key, rs in sorted(groups.items()):
        today, new = judge(rs, None), judge(rs, default)
        table.append({"benchmark": key[0], "variant": key[1], "keypoints": key[2], "path": key[3], "pairs": len(rs),
                      "today: wrong as success": today["wrong_success"], "today: correct": today["correct_success"],
                      "rule: wrong as success": new["wrong_success"], "rule: correct": new["correct_success"],
                      "correct lost": today["correct_success"] - new["correct_success"]})
    every = [r for rs in groups.values() for r in rs]
    base = judge(every, None)
    for rule in settings:
        j = judge(every, rule)
        grid.append({"min_inliers": rule.min_inliers, "min_excess": rule.min_excess, "min_overlap": rule.min_overlap,
                     "max_free_space": rule.max_free_space, "max_refinement_deg": rule.max_refinement_deg,
                     "max_refinement_m": rule.max_refinement_m, "wrong as success": j["wrong_success"], "correct kept": j["correct_success"],
                     "correct lost %": round(100 * (1 - j["correct_success"] / max(1, base["correct_success"])), 2)})
    print_table(table, list(table[0]) if table else [])
    print()
    best = sorted(grid, key=lambda g: (g["wrong as success"], g["correct lost %"]))[:12]
    print_table(best, list(grid[0]))
    print()
    print_table(evidence_spread(every), ["path", "poses", "count", "free space p50", "p95", "max", "min", "overlap p5", "p50"])
    print()
    refine = refinement_table(every)
    print_table(refine, list(refine[0]) if refine else [])
    print()
    verdicts = icp_verdict_table(every)
    print_table(verdicts, list(verdicts[0]) if verdicts else [])
    recall = recall_table(every, default)
    if recall:
        print()
        print_table(recall, list(recall[0]))
    write_json(args.out, {"seconds": time.perf_counter() - t0, "default_rule": vars(default), "table": table,
                          "grid": grid, "refinement": refine, "icp_verdicts": verdicts, "recall": recall, "rows": rows})


if __name__ == "__main__":
    main()
