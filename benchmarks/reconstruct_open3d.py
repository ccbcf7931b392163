"""Open3D's reconstruction recipe on a folder of fragments, written as ``mvdesc reconstruct`` writes
its results, so one evaluator (:mod:`benchmarks.reconstruct`) scores both.

The recipe of Open3D's reconstruction system (``register_fragments`` then ``refine_registration``):
every fragment downsampled to ``--voxel`` with normals (``2 voxel`` radius, 30 neighbours) and FPFH
(``5 voxel``, 100 neighbours); every pair ``i < j`` registered by feature-matching RANSAC (mutual
filter, 3 points, ``--iterations``, ``--confidence``, edge-length 0.9 and distance checkers at
``1.4 voxel``; seeded, one thread), rejected when RANSAC found nothing or by its information-matrix
check (``information[5, 5] / min(points) < 0.3`` at ``1.4 voxel``); neighbours ``j = i + 1`` are
odometry edges, the other pairs uncertain loop closures; the graph optimised and pruned; each kept
edge refined by multiscale point-to-plane ICP (``voxel``, ``voxel / 2``, ``voxel / 4``; 50, 30, 14
iterations; ``1.4 voxel``) with its information matrix at the finest scale, and the graph optimised
again. The optimisation is the reconstruction's own (:func:`mvdesc.reconstruct.posegraph.optimise`)
with Open3D's recipe's settings (pruning 0.25, loop-closure preference 5). Open3D's recipe chains
the sensor's odometry for the initial poses, which fragments alone do not have: the spanning tree
stands in for it.

Writes ``OUT/trajectory.log``, ``OUT/edges.json`` (per pair: ``i``, ``j``, ``kind``, ``success``,
``reason``, ``pose`` (the final one: ICP's for edges kept by the first optimisation, else RANSAC's),
``ransac_pose``, ``kept_first`` / ``kept``) and ``OUT/reconstruction.json`` (settings, counts,
timings, unplaced fragments).

    python -m benchmarks.reconstruct_open3d /work/redkitchen-fused/7-scenes-redkitchen --out /work/runs3/a3/open3d
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine
from benchmarks.reconstruct_reference import PREFERENCE_LOOP_CLOSURE, fragment_files, information_matrix, load_voxel_clouds
from mvdesc._open3d import RNG_LOCK, open3d
from mvdesc.executors import pin_threads
from mvdesc.io.atomic import write_text
from mvdesc.reconstruct import GRAPH_DISTANCE_FACTOR, ReconstructOptions
from mvdesc.reconstruct.outputs import write_trajectory
from mvdesc.reconstruct.posegraph import Edge, optimise
from mvdesc.threedmatch import parse_fragments

GRAPH = ReconstructOptions()
INFORMATION_CHECK = 0.3  # Open3D's recipe: information[5, 5] / min(points) below this rejects a registration


def fpfh(cloud, voxel: float):
    """FPFH of every point of ``cloud`` (normals set): 5 voxel radius, 100 neighbours."""
    o3d = open3d()
    return o3d.pipelines.registration.compute_fpfh_feature(cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))


def ransac(source, target, source_f, target_f, distance: float, iterations: int, confidence: float, seed: int) -> np.ndarray | None:
    """Open3D's feature-matching RANSAC of ``source`` onto ``target``, seeded on one thread; the
    transform (4, 4, source -> target) or None when it found none."""
    reg = open3d().pipelines.registration
    with RNG_LOCK:
        open3d().utility.random.seed(int(seed))
        result = reg.registration_ransac_based_on_feature_matching(
            source, target, source_f, target_f, True, distance, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(distance)],
            reg.RANSACConvergenceCriteria(iterations, confidence))
    transform = np.asarray(result.transformation, dtype=np.float64).copy()
    return None if np.trace(transform) == 4.0 else transform


SCALES = ((1.0, 50), (0.5, 30), (0.25, 14))  # Open3D's recipe's multiscale ICP: voxel fractions and iterations


def scale_samples(path: Path, voxel: float) -> list:
    """One fragment's samples for :func:`multiscale_icp`: the library's reader, then Open3D clouds on
    ``voxel * f`` grids (each f of :data:`SCALES`) with normals from a ``2 voxel * f`` radius."""
    from mvdesc._open3d import point_cloud
    from mvdesc.io import read_cloud

    o3d = open3d()
    full = point_cloud(read_cloud(path).points)
    out = []
    for f, _ in SCALES:
        down = full.voxel_down_sample(voxel * f)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel * f, max_nn=30))
        out.append(down)
    return out


def multiscale_icp(source: list, target: list, start: np.ndarray, distance: float) -> np.ndarray:
    """Open3D's recipe's refinement: point-to-plane ICP on each scale's samples in turn
    (:func:`scale_samples`; 50, 30, 14 iterations) at ``distance``. Returns the transform (4, 4, source -> target)."""
    reg = open3d().pipelines.registration
    transform = np.asarray(start, dtype=np.float64)
    for src, tgt, (_, iterations) in zip(source, target, SCALES):
        transform = np.asarray(reg.registration_icp(
            src, tgt, distance, transform, reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=iterations)).transformation).copy()
    return transform


def run_recipe(files: dict[int, Path], args) -> dict:
    """Open3D's recipe over the fragments ``files`` ({k: path}); returns poses, unplaced, edge rows, timings."""
    ks = sorted(files)
    voxel, distance = args.voxel, GRAPH_DISTANCE_FACTOR * args.voxel
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    clouds = load_voxel_clouds(files, voxel)
    feats = {k: fpfh(c, voxel) for k, c in clouds.items()}
    timing["features_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rows, edges, row_of_edge = [], [], []
    for a, i in enumerate(ks):
        for j in ks[a + 1:]:
            row = {"i": i, "j": j, "kind": "odometry" if j == i + 1 else "loop", "success": False, "reason": None,
                   "pose": None, "ransac_pose": None, "kept_first": None, "kept": None}
            rows.append(row)
            pose = ransac(clouds[j], clouds[i], feats[j], feats[i], distance, args.iterations, args.confidence, args.seed)
            if pose is None:
                row["reason"] = "ransac_found_none"
                continue
            row["pose"] = row["ransac_pose"] = pose.tolist()
            info = information_matrix(clouds[j], clouds[i], pose, distance)
            if info[5, 5] / min(len(clouds[i].points), len(clouds[j].points)) < INFORMATION_CHECK:
                row["reason"] = "information_check"
                continue
            row["success"] = True
            row_of_edge.append(len(rows) - 1)
            edges.append(Edge(ks.index(i), ks.index(j), pose, info, odometry=j == i + 1, confidence=float(info[5, 5])))
    timing["register_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    first = optimise(len(ks), edges, distance, GRAPH.edge_prune_threshold, args.preference_loop_closure)
    timing["optimise_first_s"] = time.perf_counter() - t0
    # refine the kept edges on the full clouds, then optimise again
    t0 = time.perf_counter()
    samples: dict[int, list] = {}
    refined = []
    for e, kept in enumerate(first.kept):
        row = rows[row_of_edge[e]]
        row["kept_first"] = bool(kept)
        if not kept:
            continue
        ed = edges[e]
        i, j = ks[ed.i], ks[ed.j]
        for k in (i, j):
            if k not in samples:
                samples[k] = scale_samples(files[k], voxel)
        pose = multiscale_icp(samples[j], samples[i], ed.pose, distance)
        row["pose"] = pose.tolist()
        info = information_matrix(samples[j][-1], samples[i][-1], pose, distance)
        refined.append((row_of_edge[e], Edge(ed.i, ed.j, pose, info, odometry=ed.odometry,
                                             confidence=ed.confidence)))
    timing["refine_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    final = optimise(len(ks), [ed for _, ed in refined], distance, GRAPH.edge_prune_threshold, args.preference_loop_closure)
    timing["optimise_final_s"] = time.perf_counter() - t0
    for (r, _), kept in zip(refined, final.kept):
        rows[r]["kept"] = bool(kept)
    for row in rows:
        if row["success"] and row["kept"] is None:
            row["kept"] = False
    return {"poses": {ks[n]: p for n, p in final.poses.items()}, "unplaced": {ks[n]: why for n, why in final.unplaced.items()},
            "rows": rows, "timing_s": timing}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fragments", type=Path, help="a folder of cloud_bin_k files")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--only", default=None, help="fragment indices, e.g. 0-18 (default: all)")
    ap.add_argument("--voxel", type=float, default=0.05)
    ap.add_argument("--iterations", type=int, default=100_000)
    ap.add_argument("--confidence", type=float, default=0.999)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preference-loop-closure", type=float, default=PREFERENCE_LOOP_CLOSURE)
    args = ap.parse_args()
    t0 = time.perf_counter()
    files = fragment_files(args.fragments, parse_fragments(args.only) if args.only else None)
    restore = pin_threads(1)  # seeded RANSAC and the optimisation's sums in thread order
    try:
        res = run_recipe(files, args)
    finally:
        restore()
    args.out.mkdir(parents=True, exist_ok=True)
    write_trajectory(args.out / "trajectory.log", res["poses"], len(files))
    write_text(args.out / "edges.json", json.dumps(res["rows"], indent=1) + "\n")
    rows = res["rows"]
    counts = {"fragments": len(files), "placed": len(res["poses"]), "pairs": len(rows), "successful": sum(r["success"] for r in rows),
              "kept_first": sum(bool(r["kept_first"]) for r in rows), "kept": sum(bool(r["kept"]) for r in rows)}
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    summary = {"machine": machine(), "settings": settings, "counts": counts, "unplaced": {str(k): v for k, v in res["unplaced"].items()},
               "timing_s": {**res["timing_s"], "total_s": time.perf_counter() - t0}, "fragments": sorted(files)}
    write_text(args.out / "reconstruction.json", json.dumps(summary, indent=1) + "\n")
    print(f"placed {counts['placed']} of {counts['fragments']} fragments; {counts['successful']} of {counts['pairs']} pairs registered, "
          f"{counts['kept_first']} kept by the first optimisation, {counts['kept']} by the final one; {summary['timing_s']['total_s']:.0f} s")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
