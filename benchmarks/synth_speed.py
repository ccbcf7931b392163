"""Throughput of ``mvdesc synth``: fragments per hour at full size (640x480, 50 frames, the 500^3
recipe grid), with tight fusion bounds and (optionally) the full grid, in one run; point counts
beside the real 3DMatch fragment (258k points, redkitchen cloud_bin_0). Wall time and CPU time
(all threads of the process: fragments per CPU hour). Prints a table and writes JSON. The target
is a few hundred fragments per CPU hour.

usage: python -m benchmarks.synth_speed [--fragments 3] [--full] [--out out/bench/synth_speed.json]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from benchmarks.common import print_table, write_json
from mvdesc.synth import SynthConfig, generate

REAL_POINTS = 258_342  # official 7-scenes-redkitchen cloud_bin_0


def run(bounds: str, fragments: int, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        summary = generate(tmp, SynthConfig(scenes=1, seed=seed, fragments_per_scene=fragments, bounds=bounds))[0]
        secs, cpu = time.perf_counter() - t0, time.process_time() - c0
    pts = [f["points"] for f in summary["fragments"]]
    return {"bounds": bounds, "fragments": fragments, "seconds": round(secs, 1),
            "fragments_per_hour": round(3600 * fragments / secs, 1), "cpu_s": round(cpu, 1),
            "fragments_per_cpu_hour": round(3600 * fragments / cpu, 1),
            "render_s_per_fragment": round(summary["timing_s"]["render"] / fragments, 2),
            "fuse_s_per_fragment": round(summary["timing_s"]["fuse"] / fragments, 2),
            "points_mean": int(np.mean(pts)), "points_min": int(min(pts)), "points_max": int(max(pts)),
            "points_vs_real": round(float(np.mean(pts)) / REAL_POINTS, 2), "pairs": summary["pairs"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fragments", type=int, default=3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--full", action="store_true", help="also time the full 500^3 grid")
    ap.add_argument("--out", default="out/bench/synth_speed.json")
    args = ap.parse_args()
    rows = [run("tight", args.fragments, args.seed)]
    if args.full:
        rows.append(run("full", args.fragments, args.seed))
    print_table(rows, list(rows[0]))
    write_json(args.out, {"rows": rows, "real_points": REAL_POINTS})


if __name__ == "__main__":
    main()
