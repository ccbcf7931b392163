"""Where does SC2 lose a low-overlap pair: in the candidates, in the hypotheses, or in the choice?

Reads a finished ``benchmarks.heldout_lowoverlap`` run (its ``results.json``: which pairs the
default path registered) and the descriptor cache it used, and for every pair measures with the
ground truth what no registration can see:

* **true inliers** of each candidate set (``mutual``, ``both``, ``top2``, and each keypoint's
  nearest from both sides kept where Lowe's ratio d1 / d2 is below 0.9): candidates whose source
  keypoint the true pose takes within ``--tolerance`` (0.10 m, the benchmark's tau1) of its target;
* the support of SC2's best hypothesis against the true pose's own (the true inliers of its
  candidates, SC2's setting of the run, ``--setting``): where a wrong pose gathers more keypoint
  support than the true pose does, no ranking by keypoint consensus can pick the right one;
* the rank of the first right pose (15 degrees, 30 cm) among up to ``--alternatives`` distinct SC2
  hypotheses (:func:`mvdesc.registration.sc2.sc2_estimate`'s ``alternatives``; ``register``
  scores the first ``RansacOptions.verify`` of them on the clouds).

Prints medians for registered and failed pairs, naming the CPU; writes every pair's figures as JSON:

    python -m benchmarks.studies.sc2_oracle --run /work/runs9/s31-fresh --cache /work/runs9/s31-fresh-cache \\
        --data /work/data/synth-v2 --out /work/runs11/sc2-oracle.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json
from benchmarks.lowoverlap import is_right, parse_setting
from mvdesc.evaluation import Variant
from mvdesc.registration import rotation_error_deg, translation_error
from mvdesc.registration.matching import candidate_matches
from mvdesc.registration.sc2 import sc2_estimate
from mvdesc.threedmatch import read_gt_log

SETS = ("mutual", "both", "top2", "ratio0.9")
RATIO = 0.9


def ratio_matches(ds: np.ndarray, dt: np.ndarray, ratio: float = RATIO) -> np.ndarray:
    """Each keypoint's nearest neighbour from both sides where its distance is below ``ratio``
    times the second nearest's (Lowe's test): (C, 2) int64 ``(s, t)`` rows, each pair once."""
    from scipy.spatial import cKDTree

    rows = []
    for a, b, flip in ((ds, dt, False), (dt, ds, True)):
        d, i = cKDTree(b).query(a, k=2)
        keep = np.flatnonzero(d[:, 0] < ratio * d[:, 1])
        r = np.stack((keep, i[keep, 0]), 1)
        rows.append(r[:, ::-1] if flip else r)
    return np.unique(np.concatenate(rows).astype(np.int64), axis=0)


def true_inliers(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, truth: np.ndarray, tolerance: float) -> np.ndarray:
    """(C,) bool: the true pose ``truth`` (4, 4) takes ``src[corr[:, 0]]`` within ``tolerance`` m of ``tgt[corr[:, 1]]``."""
    moved = src[corr[:, 0]] @ truth[:3, :3].T + truth[:3, 3]
    return np.linalg.norm(moved - tgt[corr[:, 1]], axis=1) < tolerance


def pair_figures(fi, fj, truth: np.ndarray, keypoints: int, options, alternatives: int, tolerance: float) -> dict:
    """The figures of one pair (source fragment j, target i; ``fi`` / ``fj`` the cache's npz)."""
    src, tgt = fj["coords"][:keypoints].astype(np.float64), fi["coords"][:keypoints].astype(np.float64)
    ds, dt = fj["descriptors"][:keypoints], fi["descriptors"][:keypoints]
    out = {}
    for name in SETS:
        corr = ratio_matches(ds, dt) if name == "ratio0.9" else candidate_matches(ds, dt, name)[0]
        out[name] = {"candidates": int(len(corr)), "true": int(true_inliers(src, tgt, corr, truth, tolerance).sum())}
    corr, _ = candidate_matches(ds, dt, options.candidates, options.candidate_limit)
    truth_in = int(true_inliers(src, tgt, corr, truth, tolerance).sum())
    _, info = sc2_estimate(src, tgt, corr, options.sc2, alternatives=alternatives)
    alts = info["alternatives"]
    rank = next((k for k, a in enumerate(alts)
                 if is_right((rotation_error_deg(a["transformation"], truth), translation_error(a["transformation"], truth)))), None)
    moved = src @ truth[:3, :3].T + truth[:3, 3]
    reachable = int((np.linalg.norm(moved[:, None, :] - tgt[None], axis=2).min(1) < tolerance).sum())  # keypoints with a true partner
    return {**out, "estimator_true": truth_in, "best_support": int(alts[0]["support"]), "right_rank": rank,
            "distinct": len(alts), "reachable": reachable}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="a benchmarks.heldout_lowoverlap --out (its results.json)")
    ap.add_argument("--cache", default=None, help="the descriptor cache's root it used (default: --run)")
    ap.add_argument("--data", required=True, help="the rooms' folder (the gt.log of each scene)")
    ap.add_argument("--setting", default="sc2/both", help="the run's setting whose outcome is judged")
    ap.add_argument("--variants", default="plain,rotated")
    ap.add_argument("--alternatives", type=int, default=64, help="distinct SC2 hypotheses searched for a right pose")
    ap.add_argument("--tolerance", type=float, default=0.10, help="metres: a true inlier's residual under the true pose")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    res = json.loads((Path(args.run) / "results.json").read_text())
    setting = parse_setting(args.setting)
    keypoints = res["keypoints"][setting.name]
    keys = list((Path(args.cache or args.run) / "cache").iterdir())
    if len(keys) != 1:
        sys.exit(f"error: expected one describer key under {args.cache or args.run}/cache, found {len(keys)}")
    rows, gts = [], {}
    for kind in args.variants.split(","):
        folder = keys[0] / (Variant("rotated") if kind == "rotated" else Variant()).key
        for r in res["runs"][f"{kind}/{setting.name}"]["methods"]["mvdesc"]["pairs"]:
            scene, i, j = r["scene"], r["i"], r["j"]
            gt = gts.setdefault(scene, read_gt_log(Path(args.data) / scene / "gt.log"))
            fi, fj = (np.load(folder / scene / f"cloud_bin_{k}.npz") for k in (i, j))
            truth = fi["rotation"] @ gt[(i, j)] @ np.linalg.inv(fj["rotation"])
            rows.append({"variant": kind, "scene": scene, "i": i, "j": j, "registered": bool(r["success"]),
                         **pair_figures(fi, fj, truth, keypoints, setting.options, args.alternatives, args.tolerance)})
        print(f"{kind}: {sum(r['variant'] == kind for r in rows)} pairs", file=sys.stderr, flush=True)
    table = []
    for kind in args.variants.split(","):
        for registered in (True, False):
            sel = [r for r in rows if r["variant"] == kind and r["registered"] == registered]
            if not sel:
                continue
            med = {n: float(np.median([r[n]["true"] for r in sel])) for n in SETS}
            table.append({
                "variant": kind, "pairs": "registered" if registered else "not registered", "n": len(sel),
                **{f"true inliers, {n} (median)": f"{med[n]:g} of {np.median([r[n]['candidates'] for r in sel]):g}" for n in SETS},
                "best is wrong, more support than the true pose": sum(r["right_rank"] != 0 and r["best_support"] > r["estimator_true"] for r in sel),
                f"right pose among {args.alternatives} distinct": sum(r["right_rank"] is not None for r in sel),
                "among the first 8": sum(r["right_rank"] is not None and r["right_rank"] < 8 for r in sel)})
    m = machine()
    print(f"# {m['cpu']}, load {m['load_average']}")
    print_table(table, list(table[0]))
    write_json(args.out, {"args": vars(args), "table": table, "rows": rows})


if __name__ == "__main__":
    main()
