"""The held-out simulated benchmark: rooms of a seed no checkpoint was trained or validated on,
scanned and fused with the full 3DMatch recipe (640x480 frames, 6 mm TSDF, 50 frames per
fragment, as the real test scenes are), evaluated with the 3DMatch protocol for several methods
on the same keypoints, so that the domain gap (published weights: real scans vs simulated) and
the training gap (ours vs published on our own kind of data) are each a number.

The rooms are a recipe, not data: ``mvdesc synth OUT --seed 4242 --scenes 4 --fragments-per-scene 8
--min-overlap 0.3`` (kinds in turn: bathroom, bedroom, corridor, kitchen), made here when missing.

    python -m benchmarks.heldout_synth --published ../shared/weights/mvdesc-3dmatch --out /work/heldout

Writes OUT/results.md and results.json (per method: FMR at 0.05 / 0.2, inlier ratio, correct
matches, registration success) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.common import print_table, write_json

SEED, SCENES, FRAGMENTS = 4242, 4, 8


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--checkpoint", default=None, help="ours (default: the bundled default checkpoint)")
    ap.add_argument("--published", default=None, help="the published weights folder (optional row)")
    ap.add_argument("--keypoints", type=int, default=250)
    ap.add_argument("--scenes", type=int, default=SCENES)
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.out)
    data = out / "data"
    exe = str(Path(sys.executable).with_name("mvdesc"))
    t0 = time.perf_counter()
    names = [f"synth-s{SEED}-{i:04d}" for i in range(args.scenes)]
    if not all((data / n / "synth.json").is_file() for n in names):
        subprocess.run([exe, "synth", str(data), "--seed", str(SEED), "--scenes", str(args.scenes), "--fragments-per-scene",
                        str(FRAGMENTS), "--min-overlap", "0.3"], check=True)
    synth_s = time.perf_counter() - t0
    runs = {"ours": ["--checkpoint", args.checkpoint] if args.checkpoint else [], "fpfh": ["--no-model", "--baseline", "fpfh"]}
    if args.published:
        runs["published"] = ["--checkpoint", args.published]
    rows, wall = [], {"synth": synth_s}
    for name, extra in runs.items():
        t = time.perf_counter()
        res_dir = out / name
        subprocess.run([exe, "eval", str(data), "--keypoints", str(args.keypoints), "--out", str(res_dir), "--no-plots",
                        "--jobs", str(args.jobs), *extra], check=True)
        wall[name] = time.perf_counter() - t
        res = json.loads((res_dir / "results.json").read_text())
        for method, m in res["methods"].items():
            a = m["average"]
            rows.append({"method": f"{name}: {method}", "pairs": a["pairs"], "FMR@0.05": round(100 * a["fmr_0.05"], 1),
                         "FMR@0.2": round(100 * a["fmr_0.2"], 1), "IR": round(100 * a["inlier_ratio"], 1),
                         "correct": round(a["correct"], 1), "success": round(100 * a["success_all_pairs"], 1),
                         "ms/kp": round(m["ms_per_keypoint"]["total"], 1)})
    cols = list(rows[0])
    print_table(rows, cols)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)] + ["| " + " | ".join(str(r[c]) for c in cols) + " |"
                                                                       for r in rows]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    write_json(out / "results.json", {"seed": SEED, "scenes": names, "keypoints": args.keypoints, "rows": rows, "wall_s": wall})


if __name__ == "__main__":
    main()
