"""``mvdesc register`` of the shared redkitchen pair against Open3D's tutorial pipeline
(:mod:`benchmarks.tools.open3d_tutorial`), both timed as whole processes, paired and interleaved
(one warm-up of each, then A B A B ...): each side's wall and CPU seconds, the ratio (the median of
the pairs' ratios, robust to the machine's drift), and every run's pose error against the pair's
``gt.log``, naming the CPU and its instruction sets.

usage: python -m benchmarks.speed_register [--pairs 3] [--keypoints 1000] [--checkpoint C] [-- extra register flags]
(``python -m benchmarks.speed --parts register`` runs the same.)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json

TUTORIAL = Path(__file__).resolve().parent / "tools" / "open3d_tutorial.py"
PAIR = "data/3dmatch/fragments/7-scenes-redkitchen"


def _timed(cmd: list[str], env: dict) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall and CPU (user + sys of the child) seconds of one process running ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc


def commands(checkpoint: str, folder: Path, keypoints: int, out: Path, extra: list[str]) -> dict[str, list[str]]:
    """The two commands: ``mvdesc register`` (source cloud_bin_1 onto cloud_bin_0, seed 0) and the tutorial script."""
    src, tgt = folder / "cloud_bin_1.ply", folder / "cloud_bin_0.ply"
    exe = str(Path(sys.executable).with_name("mvdesc"))
    ck = ["--checkpoint", checkpoint] if checkpoint else []
    return {
        "mvdesc register": [exe, "register", str(src), str(tgt), "--num-keypoints", str(keypoints), "--seed", "0", *ck,
                            "--json", str(out / "mvdesc.json"), *extra],
        "Open3D tutorial": [sys.executable, str(TUTORIAL), str(src), str(tgt), "--json", str(out / "open3d.json")],
    }


def register_rows(checkpoint: str, folder: Path, keypoints: int, pairs: int = 3, extra: list[str] | None = None) -> list[dict]:
    """One row per side (wall seconds of every counted run, min and median, CPU seconds, the pose
    errors) and a ratio row (median of paired ratios, and its range)."""
    from mvdesc.registration import rotation_error_deg, translation_error
    from mvdesc.threedmatch import read_gt_log

    truth = read_gt_log(folder / "gt.log")[(0, 1)]
    out = Path(tempfile.mkdtemp(prefix="mvdesc-speed-register-"))
    cmds = commands(checkpoint, folder, keypoints, out, list(extra or []))
    env = {k: v for k, v in os.environ.items() if k != "MVDESC_CHECKPOINT"} if checkpoint == "" else dict(os.environ)
    runs: dict[str, list[dict]] = {k: [] for k in cmds}
    for i in range(pairs + 1):  # the first pair warms the caches and is not counted
        for label, cmd in cmds.items():
            wall, cpu, proc = _timed(cmd, env)
            res = json.loads((out / ("mvdesc.json" if label == "mvdesc register" else "open3d.json")).read_text())
            est = np.asarray(res["transformation"], dtype=np.float64)
            run = {"wall_s": wall, "cpu_s": cpu, "exit": proc.returncode, "rotation_deg": rotation_error_deg(est, truth),
                   "translation_cm": 100 * translation_error(est, truth), "stage_s": res.get("timing_s"),
                   "success": res.get("success", True)}
            if i > 0:
                runs[label].append(run)
    rows = []
    for label, rs in runs.items():
        walls = [r["wall_s"] for r in rs]
        rows.append({"part": "register", "what": label, "keypoints": keypoints if label == "mvdesc register" else "every voxel",
                     "runs_wall_s": " ".join(f"{w:.2f}" for w in walls), "min_s": round(min(walls), 2),
                     "median_s": round(statistics.median(walls), 2),
                     "cpu_s": round(statistics.median(r["cpu_s"] for r in rs), 2),
                     "rotation_deg": " ".join(f"{r['rotation_deg']:.3f}" for r in rs),
                     "translation_cm": " ".join(f"{r['translation_cm']:.2f}" for r in rs),
                     "success": all(r["success"] for r in rs), "exit": sorted({r["exit"] for r in rs}),
                     "stage_s": " ".join(f"{k} {v:.2f}" for k, v in (rs[-1]["stage_s"] or {}).items())})
    ratios = [a["wall_s"] / b["wall_s"] for a, b in zip(runs["mvdesc register"], runs["Open3D tutorial"])]
    rows.append({"part": "register", "what": "wall ratio mvdesc / Open3D, pair by pair", "keypoints": keypoints,
                 "runs_wall_s": " ".join(f"{r:.3f}" for r in ratios), "ratio_median": round(statistics.median(ratios), 3)})
    return rows


def cpu_line() -> str:
    """The CPU and its instruction sets as :func:`mvdesc.engines.cpu.cpu_features` reports them."""
    here = machine()
    feats = [k for k, v in here["cpu_features"].items() if v and k != "native_bf16"]
    return f"{os.cpu_count()} CPUs, {here['cpu']}; {', '.join(feats) or 'no AVX-512 / AMX'}; load average {os.getloadavg()[0]:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="", help="default: the bundled default checkpoint")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=1000)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/results/speed_register.json")
    ap.add_argument("extra", nargs="*", help="further mvdesc register flags (after --)")
    args = ap.parse_args()
    rows = register_rows(args.checkpoint, Path(args.shared) / PAIR, args.keypoints, args.pairs, args.extra)
    print_table(rows, [c for c in rows[0] if c != "stage_s"])
    for r in rows[:2]:
        print(f"{r['what']} stages, last run (s): {r['stage_s']}")
    print(cpu_line())
    write_json(args.out, {"benchmark": "speed_register", "args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
