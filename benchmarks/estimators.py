"""What each registration estimator costs, by keypoint count, on real descriptors.

Reads the descriptor cache of a Kitchen benchmark run (``python -m benchmarks.redkitchen_benchmark
... --keypoints 5000 --sample-sizes 250,500,1000,2500,5000``: its ``--out`` and the describer's
cache key) and, for every pair of the chosen ground truth and every keypoint count (prefixes of the
cached keypoints), runs ``mvdesc.registration.register`` the protocol's way (the estimator alone,
no ICP, no success rule) with each estimator / candidates setting. Prints, per setting and count,
the candidates the estimator saw and its seconds per pair (median and max, from the result's
``timing_s["estimator"]``: candidates included; the candidate search alone in its own column),
naming the CPU; writes a JSON. One untimed registration first: numba's one-time set-up is not
counted. ``--repeats R`` runs each pair R times and keeps each pair's fastest (for a busy
machine). ``--check-reference`` also runs SC2's numpy definitions (``compiled=False``) on each
pair and counts the pairs whose pose and info are bit-identical to the compiled path's (slow).

    python -m benchmarks.estimators --cache /work/r9/def5000 --key <describer key> \\
        --gt-root ../shared/data/3dmatch/benchmarks/3DLoMatch --out benchmarks/results/estimators.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json
from mvdesc.registration import NoEstimate, RansacOptions, register
from mvdesc.registration.matching import candidate_matches
from mvdesc.registration.sc2 import sc2_estimate
from mvdesc.threedmatch import read_gt_log

SCENE = "7-scenes-redkitchen"
SETTINGS = (("sc2", "both"), ("sc2", "mutual"), ("ransac", "mutual"), ("ransac", "both"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", required=True, help="the benchmark run's --out (holds cache/<key>/...)")
    ap.add_argument("--key", required=True, help="the describer's cache key (a folder under CACHE/cache)")
    ap.add_argument("--gt-root", required=True, help="folder of the scene's gt.log (e.g. .../benchmarks/3DLoMatch)")
    ap.add_argument("--variant", default="plain", help="the cache's variant folder")
    ap.add_argument("--sizes", default="250,500,1000,2500,5000")
    ap.add_argument("--settings", default=",".join(f"{e}:{c}" for e, c in SETTINGS),
                    help="estimator:candidates pairs, comma-separated")
    ap.add_argument("--repeats", type=int, default=1, help="runs per pair; each pair's fastest counts")
    ap.add_argument("--check-reference", action="store_true",
                    help="compare SC2's compiled path with its numpy definitions on every pair")
    ap.add_argument("--out", default="benchmarks/results/estimators.json")
    args = ap.parse_args()
    root = Path(args.cache) / "cache" / args.key / args.variant / SCENE
    if not root.is_dir():
        sys.exit(f"error: no descriptor cache at {root}")
    gt = read_gt_log(Path(args.gt_root) / SCENE / "gt.log")
    pairs = [(i, j) for i, j in sorted(gt) if (root / f"cloud_bin_{i}.npz").is_file() and (root / f"cloud_bin_{j}.npz").is_file()]
    frags = {k: np.load(root / f"cloud_bin_{k}.npz") for k in sorted({k for p in pairs for k in p})}
    sizes = [int(v) for v in args.sizes.split(",")]
    rows = []
    first = frags[pairs[0][0]]
    register(first["coords"][:50], first["coords"][:50], first["descriptors"][:50], first["descriptors"][:50], rule=None)
    for setting in args.settings.split(","):
        estimator, candidates = setting.split(":")
        opts = RansacOptions(seed=0, estimator=estimator, candidates=candidates)
        for n in sizes:
            seconds, search, counts, same = [], [], [], 0
            for i, j in pairs:
                fi, fj = frags[i], frags[j]
                src, tgt, dsrc, dtgt = fj["coords"][:n], fi["coords"][:n], fj["descriptors"][:n], fi["descriptors"][:n]
                best, best_search = np.inf, np.inf
                for _ in range(max(1, args.repeats)):
                    t0 = time.perf_counter()
                    corr, _ = candidate_matches(dsrc, dtgt, candidates, opts.candidate_limit)
                    best_search = min(best_search, time.perf_counter() - t0)
                    reg = register(src, tgt, dsrc, dtgt, opts, rule=None)
                    best = min(best, reg.timing_s["estimator"])
                seconds.append(best)
                search.append(best_search)
                counts.append(reg.num_correspondences)
                if args.check_reference and estimator == "sc2":
                    same += _same_as_reference(src, tgt, corr, opts.sc2)
            rows.append({"estimator": estimator, "candidates": candidates, "keypoints": n, "pairs": len(pairs),
                         "candidates median": int(np.median(counts)), "s/pair median": round(float(np.median(seconds)), 3),
                         "s/pair max": round(float(np.max(seconds)), 3),
                         "candidate search s/pair median": round(float(np.median(search)), 3)})
            if args.check_reference and estimator == "sc2":
                rows[-1]["identical to the numpy definitions"] = f"{same} of {len(pairs)}"
            print(f"{estimator}/{candidates} {n}: {rows[-1]['s/pair median']} s median", file=sys.stderr, flush=True)
    info = machine()
    print(f"CPU: {info.get('cpu')} ({info.get('cpu_features')}), load {info.get('load_average')}")
    print_table(rows, list(dict.fromkeys(k for r in rows for k in r)))
    write_json(args.out, {"machine": info, "pairs": [list(p) for p in pairs], "repeats": args.repeats, "rows": rows})


def _same_as_reference(src, tgt, corr, sc2_opts) -> bool:
    """Whether SC2's compiled path and its numpy definitions give the same bits on one pair
    (the same NoEstimate reason where both find none)."""
    out = []
    for compiled in (True, False):
        try:
            pose, info = sc2_estimate(np.asarray(src, dtype=np.float64), np.asarray(tgt, dtype=np.float64), corr, sc2_opts,
                                      compiled=compiled)
            out.append((pose.tobytes(), info))
        except NoEstimate as exc:
            out.append(exc.reason)
    return out[0] == out[1]


if __name__ == "__main__":
    main()
