"""``mvdesc reconstruct`` on a scene's fragments against a reference trajectory, beside Open3D's recipe,
and the job's throughput.

Scoring: runs (or, when their folders hold a finished run, reads) ``mvdesc reconstruct`` with the
bundled default on all pairs (``--ours``) and Open3D's recipe (:mod:`benchmarks.reconstruct_open3d`,
``--open3d``), and scores each against the reference (:mod:`benchmarks.reconstruct_reference`,
``--reference``): fragments placed, position RMSE / largest (cm), rotation RMSE / largest (degrees),
and the wrong edges (off the reference's relative pose by more than 15 degrees or 30 cm) among the
pairs tried, among those that entered the graph and among those the optimised graph kept. Prints
the acceptance (every fragment placed, no wrong edge kept, position RMSE <= 1.0 cm and largest
<= 2.5 cm) for ours.

Throughput (``--throughput``): fresh runs (own output and cache) on ``--throughput-fragments`` with 1
and 2 local workers and with Ray (2 workers) when ray is installed: fragments described per second
and pairs registered per second (from each run's ``reconstruction.json`` stage timings), and the
time those rates give for the 3DMatch test set (8 scenes, 433 fragments, about 11 800 pairs within
scenes) on N workers, one core each, at the parallel efficiency the second worker showed here.

    python -m benchmarks.reconstruct --fragments /work/redkitchen-fused/7-scenes-redkitchen \\
        --reference /work/runs3/a3/reference --work /work/runs3/a3 --throughput --out benchmarks/results/reconstruct.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import machine, print_table, write_json
from mvdesc.evaluation.trajectory import compute_edge_counts, compute_edge_verdicts, compute_trajectory_errors
from mvdesc.reconstruct import read_trajectory

THREEDMATCH_FRAGMENTS, THREEDMATCH_PAIRS = 433, 11_800
ACCEPT_RMSE_M, ACCEPT_MAX_M = 0.010, 0.025


def run(cmd: list[str], log: Path) -> None:
    """Run ``cmd`` at low priority, its output into ``log``; exit with its tail when it fails."""
    print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
    with open(log, "w") as fh:
        rc = subprocess.call(["nice", "-n", "10", *cmd], stdout=fh, stderr=subprocess.STDOUT)
    if rc != 0:
        sys.exit(f"error: {' '.join(cmd)} exited {rc}; see {log}:\n" + "".join(log.read_text().splitlines(True)[-10:]))


def mvdesc_cmd() -> list[str]:
    return [sys.executable, "-m", "mvdesc.cli"]


def ensure_ours(fragments: Path, out: Path, workers: int, extra: list[str] = ()) -> None:
    """``mvdesc reconstruct`` into ``out`` unless it already finished there (a rerun resumes)."""
    if not (out / "reconstruction.json").is_file():
        out.mkdir(parents=True, exist_ok=True)
        run([*mvdesc_cmd(), "reconstruct", str(fragments), "--out", str(out), "--workers", str(workers), "--no-progress", *extra],
            out.parent / f"{out.name}.log")


def ensure_open3d(fragments: Path, out: Path, only: str | None) -> None:
    if not (out / "reconstruction.json").is_file():
        out.mkdir(parents=True, exist_ok=True)
        run([sys.executable, "-m", "benchmarks.reconstruct_open3d", str(fragments), "--out", str(out), *(["--only", only] if only else [])],
            out.parent / f"{out.name}.log")


def score(name: str, out: Path, reference: dict) -> dict:
    """One method's figures against the reference (the folder's trajectory.log and edges.json)."""
    poses = read_trajectory(out / "trajectory.log")
    edges = [e for e in json.loads((out / "edges.json").read_text()) if e.get("kind") != "planted"]
    err = compute_trajectory_errors(poses, reference)
    verdicts = compute_edge_verdicts(edges, reference)
    counts = compute_edge_counts(verdicts)
    worst = sorted(err.position_m.items(), key=lambda kv: -kv[1])[:3]
    wrong_kept = [{"i": v.i, "j": v.j, "rotation_error_deg": round(v.rotation_error_deg, 2),
                   "translation_error_cm": round(100 * v.translation_error_m, 1)} for v in verdicts if v.success and v.kept and v.wrong]
    return {"method": name, "out": str(out), "fragments": len(reference), "placed": len(poses), "unplaced": err.missing,
            "position_rmse_cm": round(100 * err.position_rmse_m, 2), "position_max_cm": round(100 * err.position_max_m, 2),
            "rotation_rmse_deg": round(err.rotation_rmse_deg, 3), "rotation_max_deg": round(err.rotation_max_deg, 3),
            "worst_fragments_cm": [[k, round(100 * v, 2)] for k, v in worst], "edges": counts, "wrong_kept": wrong_kept,
            "errors": err.to_dict()}


def acceptance(row: dict) -> dict:
    return {"every_fragment_placed": not row["unplaced"], "no_wrong_edge_kept": row["edges"]["wrong_kept"] == 0,
            "position_rmse_le_1cm": row["position_rmse_cm"] <= 100 * ACCEPT_RMSE_M,
            "position_max_le_2_5cm": row["position_max_cm"] <= 100 * ACCEPT_MAX_M}


def rates(out: Path) -> dict:
    """Fragments described / s and pairs registered / s of a finished run (its stage timings)."""
    s = json.loads((out / "reconstruction.json").read_text())
    c, t = s["counts"], s["timing_s"]
    return {"fragments": c["described"], "describe_s": round(t["describe_s"], 1), "pairs": c["pairs_registered"],
            "pairs_s": round(t["pairs_s"], 1), "fragments_per_s": round(c["described"] / t["describe_s"], 3),
            "pairs_per_s": round(c["pairs_registered"] / t["pairs_s"], 3), "total_s": round(t["total_s"], 1)}


def throughput(fragments: Path, work: Path, ray: bool) -> dict:
    """Fresh runs with 1 and 2 local workers (and Ray with 2): rates and the 3DMatch test-set estimate."""
    configs = [("local", 1), ("local", 2)] + ([("ray", 2)] if ray else [])
    rows = []
    Path(work).mkdir(parents=True, exist_ok=True)
    for executor, workers in configs:
        with tempfile.TemporaryDirectory(dir=work, prefix=f"tp-{executor}{workers}-") as tmp:
            out = Path(tmp) / "out"
            t0 = time.perf_counter()
            ensure_ours(fragments, out, workers, ["--executor", executor])
            rows.append({"executor": executor, "workers": workers, **rates(out), "wall_s": round(time.perf_counter() - t0, 1)})
        print(f"{executor} x{workers}: {rows[-1]}", file=sys.stderr, flush=True)
    one, two = rows[0], rows[1]
    gain_f = two["fragments_per_s"] / one["fragments_per_s"]
    gain_p = two["pairs_per_s"] / one["pairs_per_s"]
    return {"runs": rows, "speedup_2_workers": {"describe": round(gain_f, 3), "pairs": round(gain_p, 3)}, "estimate": estimate(one, two)}


def estimate(one: dict, two: dict, workers: tuple[int, ...] = (1, 2, 8, 32, 128)) -> list[dict]:
    """Hours for the 3DMatch test set on N workers, one core each: N times the one-worker rates
    scaled by the parallel efficiency measured with two (``rate_2 / (2 rate_1)``, at most 1)."""
    eff_f = min(1.0, two["fragments_per_s"] / (2 * one["fragments_per_s"]))
    eff_p = min(1.0, two["pairs_per_s"] / (2 * one["pairs_per_s"]))
    out = []
    for n in workers:
        fps = one["fragments_per_s"] * (1 if n == 1 else n * eff_f)
        pps = one["pairs_per_s"] * (1 if n == 1 else n * eff_p)
        out.append({"workers": n, "describe_h": round(THREEDMATCH_FRAGMENTS / fps / 3600, 2),
                    "register_h": round(THREEDMATCH_PAIRS / pps / 3600, 2),
                    "total_h": round((THREEDMATCH_FRAGMENTS / fps + THREEDMATCH_PAIRS / pps) / 3600, 2),
                    "efficiency_describe": round(eff_f, 3), "efficiency_pairs": round(eff_p, 3)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fragments", type=Path, required=True, help="the scene's fragments (cloud_bin_k files)")
    ap.add_argument("--reference", type=Path, required=True, help="a reconstruct_reference output (its trajectory.log)")
    ap.add_argument("--work", type=Path, required=True, help="folder for the runs (ours/, open3d/, throughput)")
    ap.add_argument("--ours", type=Path, default=None, help="our run's folder (default WORK/ours-kitchen)")
    ap.add_argument("--open3d", type=Path, default=None, help="Open3D's recipe's folder (default WORK/open3d-kitchen)")
    ap.add_argument("--workers", type=int, default=2, help="workers of the scored runs")
    ap.add_argument("--throughput", action="store_true")
    ap.add_argument("--throughput-fragments", type=Path, default=None, help="fragments of the throughput runs (default --fragments)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/reconstruct.json"))
    args = ap.parse_args()
    reference = read_trajectory(args.reference / "trajectory.log")
    ours, o3d = args.ours or args.work / "ours-kitchen", args.open3d or args.work / "open3d-kitchen"
    ensure_ours(args.fragments, ours, args.workers)
    ensure_open3d(args.fragments, o3d, f"{min(reference)}-{max(reference)}")
    rows = [score("mvdesc reconstruct (bundled default, all pairs)", ours, reference), score("Open3D's recipe (FPFH 5 cm + RANSAC)", o3d, reference)]
    ref_file = args.reference / "reference.json"
    ref_meta = json.loads(ref_file.read_text()).get("recorded_vs_reference") if ref_file.is_file() else None
    info = machine()
    print(f"CPU: {info.get('cpu')} ({info.get('cpu_features')}), load {info.get('load_average')}")
    table = [{"method": r["method"], "placed": f"{r['placed']} / {r['fragments']}",
              "position RMSE / max cm": f"{r['position_rmse_cm']} / {r['position_max_cm']}",
              "rotation RMSE / max deg": f"{r['rotation_rmse_deg']:.2f} / {r['rotation_max_deg']:.2f}",
              "registered / tried": f"{r['edges']['succeeded']} / {r['edges']['tried']}",
              "wrong: tried / in graph / kept": f"{r['edges']['wrong_tried']} / {r['edges']['wrong_succeeded']} / {r['edges']['wrong_kept']}",
              "kept": r["edges"]["kept"]} for r in rows]
    if ref_meta:
        table.append({"method": "recorded poses", "placed": f"{len(reference)} / {len(reference)}",
                      "position RMSE / max cm": f"{100 * ref_meta['position_rmse_m']:.2f} / {100 * ref_meta['position_max_m']:.2f}",
                      "rotation RMSE / max deg": f"{ref_meta['rotation_rmse_deg']:.2f} / {ref_meta['rotation_max_deg']:.2f}"})
    print_table(table, list(table[0]))
    accept = acceptance(rows[0])
    print("acceptance (ours): " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in accept.items()))
    for r in rows:
        if r["wrong_kept"]:
            print(f"{r['method']}: wrong edges kept: {r['wrong_kept']}")
        print(f"{r['method']}: worst fragments (cm): {r['worst_fragments_cm']}")
    payload = {"machine": info, "fragments": str(args.fragments), "reference": str(args.reference), "rows": rows, "acceptance": accept,
               "recorded_vs_reference": ref_meta}
    if args.throughput:
        try:
            import ray  # noqa: F401
            have_ray = True
        except ImportError:
            have_ray = False
        tp = throughput(args.throughput_fragments or args.fragments, args.work, have_ray)
        print_table(tp["runs"], list(tp["runs"][0]))
        print(f"a second worker: describe x{tp['speedup_2_workers']['describe']}, pairs x{tp['speedup_2_workers']['pairs']}")
        print(f"3DMatch test set ({THREEDMATCH_FRAGMENTS} fragments, {THREEDMATCH_PAIRS} pairs), estimated:")
        print_table(tp["estimate"], list(tp["estimate"][0]))
        payload["throughput"] = {**tp, "fragments": str(args.throughput_fragments or args.fragments), "ray": have_ray}
    write_json(args.out, payload)


if __name__ == "__main__":
    main()
