"""Two evaluation runs compared pair by pair: is a difference of a few tenths of a point beyond the
pairs' own spread? (``mvdesc.evaluation.metrics.compute_paired_difference``: per-pair B - A, a
seeded bootstrap interval of its mean, the exact sign test.)

Reads the results.json of ``benchmarks/redkitchen_benchmark.py`` (runs named like
``3DLoMatch/plain``) or of ``mvdesc eval`` (one run: name it ``-``). ``--runs A:B`` compares run A
of the first file with run B of the second (the same file may be given twice); ``--runs R`` is R
in both. ``success`` is compared over the registration pairs only (non-consecutive, with gt.info),
as registration recall is; ``success_all`` over every pair, by each pair's own rule (simulated rooms
without gt.info: rotation and translation error).

usage:
  # the 2.5 cm input against full resolution, same checkpoint, same places
  python -m benchmarks.tools.paired_compare out/rk/results.json out/rk-vox/results.json \\
      --runs 3DMatch/plain:3DMatch/voxel-moved,3DLoMatch/plain:3DLoMatch/voxel-moved
  # two checkpoints on the same keypoints
  python -m benchmarks.tools.paired_compare out/rk-default/results.json out/rk-new/results.json --runs 3DLoMatch/plain
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks.common import print_table, write_json
from mvdesc.evaluation.metrics import compute_paired_difference

KEYS = ("inlier_ratio", "correct", "success", "success_all")


def run_pairs(results: dict, run: str, method: str) -> list[dict]:
    """The pair rows of ``method`` in ``run`` of a results.json (``-``: the file is one run)."""
    if "runs" in results:
        if run not in results["runs"]:
            raise KeyError(f"no run {run!r} (has {', '.join(results['runs'])})")
        methods = results["runs"][run]["methods"]
        name = results.get("methods", {}).get(method, method)
    else:
        if run != "-":
            raise KeyError(f"this results.json is one run: name it '-', not {run!r}")
        methods, name = results["methods"], method
    # mvdesc eval names a method with its model in brackets: "mvdesc (mvdesc-042dd61b9206)"
    found = [n for n in methods if n == name or n.split(" (")[0] == name]
    if len(found) != 1:
        raise KeyError(f"{'no' if not found else 'more than one'} method {method!r} in run {run!r} "
                       f"(has {', '.join(methods)})")
    return methods[found[0]]["pairs"]


def compare(a: dict, b: dict, run_a: str, run_b: str, method: str, key: str, seed: int) -> dict:
    pa, pb = run_pairs(a, run_a, method), run_pairs(b, run_b, method)
    if key == "success":  # registration recall's pairs: non-consecutive, with gt.info
        pa, pb = ([p for p in rows if p["registration_pair"] and p["success_rule"] == "gt.info"] for rows in (pa, pb))
        if not pa and not pb:
            raise ValueError("no registration pair with gt.info: compare success_all")
    field = "success" if key == "success_all" else key
    return {"run_a": run_a, "run_b": run_b, "method": method, **compute_paired_difference(pa, pb, field, seed=seed),
            "key": key}


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path, help="results.json of run(s) A")
    ap.add_argument("b", type=Path, help="results.json of run(s) B (may be the same file)")
    ap.add_argument("--runs", required=True, help="comma-separated A:B (or R for R:R)")
    ap.add_argument("--method", default="mvdesc")
    ap.add_argument("--keys", default="inlier_ratio,success", help=f"of {', '.join(KEYS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="write the comparisons as JSON here")
    args = ap.parse_args()

    keys = [k for k in args.keys.split(",") if k]
    if not keys or any(k not in KEYS for k in keys):
        fail(f"--keys takes {', '.join(KEYS)}")
    try:
        a, b = (json.loads(p.read_text()) for p in (args.a, args.b))
    except (OSError, json.JSONDecodeError) as exc:
        fail(f"cannot read results: {exc}")
    out = []
    for spec in args.runs.split(","):
        run_a, _, run_b = spec.partition(":")
        for key in keys:
            try:
                out.append(compare(a, b, run_a, run_b or run_a, args.method, key, args.seed))
            except (KeyError, ValueError) as exc:
                fail(f"{spec} {key}: {exc.args[0]}")
    pct = {"inlier_ratio": 100, "success": 100, "success_all": 100, "correct": 1}
    rows = [{"A": r["run_a"], "B": r["run_b"], "figure": r["key"], "pairs": r["pairs"],
             "A mean": f"{pct[r['key']] * r['mean_a']:.2f}", "B mean": f"{pct[r['key']] * r['mean_b']:.2f}",
             "B - A": f"{pct[r['key']] * r['mean_difference']:+.2f}",
             "95 % interval": "[{:+.2f}, {:+.2f}]".format(*(pct[r["key"]] * v for v in r["interval"])),
             "B higher / lower / equal": f"{r['b_higher']} / {r['b_lower']} / {r['equal']}",
             "sign test p": f"{r['sign_test_p']:.3f}"} for r in out]
    print_table(rows, list(rows[0]))
    print("(inlier ratio and success in percentage points; correct in matches per pair)")
    if args.out:
        write_json(args.out, {"a": str(args.a), "b": str(args.b), "comparisons": out})


if __name__ == "__main__":
    main()
