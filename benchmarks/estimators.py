"""What each registration estimator costs, by keypoint count, on real descriptors.

Reads the descriptor cache of a Kitchen benchmark run (``python -m benchmarks.redkitchen_benchmark
... --keypoints 5000 --sample-sizes 250,500,1000,2500,5000``: its ``--out`` and the describer's
cache key) and, for every pair of the chosen ground truth and every keypoint count (prefixes of the
cached keypoints), runs ``mvdesc.registration.register`` the protocol's way (the estimator alone,
no ICP, no success rule) with each estimator / candidates setting. Prints, per setting and count,
the candidates the estimator saw and its seconds per pair (median and max, from the result's
``timing_s["estimator"]``: candidates included), naming the CPU; writes a JSON.

    python -m benchmarks.estimators --cache /work/r9/def5000 --key <describer key> \\
        --gt-root ../shared/data/3dmatch/benchmarks/3DLoMatch --out benchmarks/results/estimators.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json
from mvdesc.registration import RansacOptions, register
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
    for setting in args.settings.split(","):
        estimator, candidates = setting.split(":")
        opts = RansacOptions(seed=0, estimator=estimator, candidates=candidates)
        for n in sizes:
            seconds, counts = [], []
            for i, j in pairs:
                fi, fj = frags[i], frags[j]
                reg = register(fj["coords"][:n], fi["coords"][:n], fj["descriptors"][:n], fi["descriptors"][:n], opts,
                               rule=None)
                seconds.append(reg.timing_s["estimator"])
                counts.append(reg.num_correspondences)
            rows.append({"estimator": estimator, "candidates": candidates, "keypoints": n, "pairs": len(pairs),
                         "candidates median": int(np.median(counts)), "s/pair median": round(float(np.median(seconds)), 3),
                         "s/pair max": round(float(np.max(seconds)), 3)})
            print(f"{estimator}/{candidates} {n}: {rows[-1]['s/pair median']} s median", file=sys.stderr, flush=True)
    info = machine()
    print(f"CPU: {info.get('cpu')} ({info.get('cpu_features')}), load {info.get('load_average')}")
    print_table(rows, list(rows[0]))
    write_json(args.out, {"machine": info, "pairs": [list(p) for p in pairs], "rows": rows})


if __name__ == "__main__":
    main()
