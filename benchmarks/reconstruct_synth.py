"""The simulated acceptance of ``mvdesc reconstruct``: a room from ``mvdesc synth`` (exact ground
truth), every fragment rotated at random, reconstructed with the bundled default, then again with
planted wrong edges.

The scene (``--synth``: an ``mvdesc synth`` scene folder; made with ``--seed`` / ``--fragments``
when missing) is copied with each fragment turned about its sensor (its frame's origin) by a
seeded random rotation ``R_k``; the copy's ``.info.txt`` holds ``W_k R_k^-1`` (fragment -> world),
so the ground truth is exact. The reconstruction is scored against it (every fragment placed,
position RMSE <= 2 cm and largest <= 5 cm, largest rotation error <= 1 degree). The planted run
adds mutually consistent wrong loop closures (``--planted`` edges that all place fragment m at one
wrong pose, from fragments far from it, each with the information matrix of a real neighbour
edge, so they are as confident as a good registration) through ``extra_edges``, and checks that the
optimisation prunes them all and the errors still hold.

    python -m benchmarks.reconstruct_synth --synth /work/runs3/a3/synth7070/synth-s7070-0000 --work /work/runs3/a3/synth-job \\
        --out benchmarks/results/reconstruct_synth.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.common import machine, print_table, write_json
from mvdesc.evaluation.trajectory import (
    compute_edge_counts,
    compute_edge_verdicts,
    compute_poses_from_world,
    compute_relative_pose,
    compute_trajectory_errors,
)
from mvdesc.io import read_cloud
from mvdesc.threedmatch import fragments_in, read_info, write_fragment

ACCEPT = {"position_rmse_m": 0.02, "position_max_m": 0.05, "rotation_max_deg": 1.0}


def rotated_copy(scene: Path, out: Path, seed: int) -> dict[int, np.ndarray]:
    """Write every fragment of ``scene`` turned by a seeded random rotation into ``out`` (with its
    ``.info.txt`` pose composed); returns the exact ground truth ``{k: P_k}`` (fragment k -> fragment 0)."""
    files = fragments_in(scene)
    rng = np.random.default_rng(seed)
    world = {}
    for k, path in files.items():
        rot = np.eye(4)
        rot[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        info = read_info(path.with_name(f"cloud_bin_{k}.info.txt"))
        world[k] = info["base_pose"] @ np.linalg.inv(rot)
        if not (out / f"cloud_bin_{k}.fusion.json").is_file():
            pts = read_cloud(path).points.astype(np.float64) @ rot[:3, :3].T
            write_fragment(out, k, pts.astype(np.float32), scene=info["scene"], sequence=info["sequence"],
                           first_frame=info["first_frame"], last_frame=info["last_frame"], base_pose=world[k],
                           sidecar={"rotated_from": str(path), "rotation_seed": seed})
    return compute_poses_from_world(world)


def planted_edges(truth: dict[int, np.ndarray], folder: Path, count: int, voxel: float, distance: float) -> tuple[list, dict]:
    """``count`` mutually consistent wrong edges: fragment m (the middle one) placed at one wrong pose
    (turned 90 degrees about z and moved 1.5 m) from the ``count`` fragments whose origins lie furthest
    from m's, each with the information matrix of the true neighbour edge (m - 1, m)."""
    from mvdesc.ops.sampling import voxel_centroids
    from mvdesc.reconstruct.posegraph import information

    ks = sorted(truth)
    m = ks[len(ks) // 2]
    wrong = np.eye(4)
    wrong[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    wrong[:3, 3] = [1.5, 0.0, 0.0]
    q_m = truth[m] @ wrong
    far = sorted((k for k in ks if k != m), key=lambda k: -np.linalg.norm(truth[k][:3, 3] - truth[m][:3, 3]))[:count]
    samples = {k: voxel_centroids(read_cloud(folder / f"cloud_bin_{k}.ply").points, voxel) for k in (m - 1, m)}
    # Open3D's threaded sums move the last digits from one process to the next; rounded, the planted
    # edges (part of the job's settings) are the same in every run, so the benchmark resumes
    info = np.round(information(samples[m], samples[m - 1], compute_relative_pose(truth, m - 1, m), distance), 3)
    edges = [(i, m, np.linalg.inv(truth[i]) @ q_m, info) for i in far]
    return edges, {"fragment": m, "from": far, "offset": wrong.tolist()}


def score(result_edges: list[dict], poses: dict[int, np.ndarray], truth: dict[int, np.ndarray]) -> dict:
    err = compute_trajectory_errors(poses, truth)
    real = [e for e in result_edges if e.get("kind") != "planted"]
    planted = [e for e in result_edges if e.get("kind") == "planted"]
    counts = compute_edge_counts(compute_edge_verdicts(real, truth))
    row = {"placed": len(poses), "fragments": len(truth), "unplaced": err.missing,
           "position_rmse_cm": round(100 * err.position_rmse_m, 2), "position_max_cm": round(100 * err.position_max_m, 2),
           "rotation_rmse_deg": round(err.rotation_rmse_deg, 3), "rotation_max_deg": round(err.rotation_max_deg, 3),
           "edges": counts, "planted": len(planted), "planted_kept": sum(bool(e.get("kept")) for e in planted)}
    row["accepted"] = bool(not err.missing and err.position_rmse_m <= ACCEPT["position_rmse_m"] and err.position_max_m <= ACCEPT["position_max_m"]
                           and err.rotation_max_deg <= ACCEPT["rotation_max_deg"] and counts["wrong_kept"] == 0 and row["planted_kept"] == 0)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--synth", type=Path, required=True, help="an mvdesc synth scene folder (made when missing)")
    ap.add_argument("--seed", type=int, default=7070, help="synth seed when the scene is made (not a training or benchmark seed)")
    ap.add_argument("--fragments", type=int, default=32, help="fragments when the scene is made")
    ap.add_argument("--rotation-seed", type=int, default=0)
    ap.add_argument("--planted", type=int, default=3, help="planted wrong edges (0: none)")
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/reconstruct_synth.json"))
    args = ap.parse_args()
    if not args.synth.is_dir() or not fragments_in(args.synth):
        subprocess.check_call(["nice", "-n", "10", sys.executable, "-m", "mvdesc.cli", "synth", str(args.synth.parent), "--scenes", "1",
                               "--seed", str(args.seed), "--fragments-per-scene", str(args.fragments)])
    from mvdesc.reconstruct import ReconstructOptions, reconstruct

    folder = args.work / "rotated"
    truth = rotated_copy(args.synth, folder, args.rotation_seed)
    rows = []
    cache = args.work / "cache"
    t0 = time.perf_counter()
    res = reconstruct(folder, args.work / "plain", ReconstructOptions(), executor="local", workers=args.workers, cache_dir=cache,
                      log=lambda m: print(m, file=sys.stderr, flush=True))
    rows.append({"run": "rotated", **score(res.edges, res.poses, truth), "seconds": round(time.perf_counter() - t0, 1)})
    plant_meta = None
    if args.planted:
        voxel = res.summary["canonical_voxel"]
        extra, plant_meta = planted_edges(truth, folder, args.planted, voxel, res.summary["settings"]["graph_distance"])
        t0 = time.perf_counter()
        res2 = reconstruct(folder, args.work / "planted", ReconstructOptions(), executor="local", workers=args.workers, cache_dir=cache,
                           extra_edges=extra, log=lambda m: print(m, file=sys.stderr, flush=True))
        rows.append({"run": f"rotated + {args.planted} planted wrong edges", **score(res2.edges, res2.poses, truth),
                     "seconds": round(time.perf_counter() - t0, 1)})
    info = machine()
    print(f"CPU: {info.get('cpu')} ({info.get('cpu_features')}), load {info.get('load_average')}")
    table = [{"run": r["run"], "placed": f"{r['placed']} / {r['fragments']}",
              "position RMSE / max cm": f"{r['position_rmse_cm']} / {r['position_max_cm']}",
              "rotation RMSE / max deg": f"{r['rotation_rmse_deg']:.2f} / {r['rotation_max_deg']:.2f}",
              "wrong: in graph / kept": f"{r['edges']['wrong_succeeded']} / {r['edges']['wrong_kept']}",
              "planted kept": f"{r['planted_kept']} / {r['planted']}", "accepted": r["accepted"]} for r in rows]
    print_table(table, list(table[0]))
    write_json(args.out, {"machine": info, "scene": str(args.synth), "rotation_seed": args.rotation_seed, "planted": plant_meta,
                          "acceptance": ACCEPT, "rows": rows,
                          "settings": json.loads(json.dumps(res.summary.get("settings", {}), default=str))})


if __name__ == "__main__":
    main()
