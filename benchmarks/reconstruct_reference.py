"""A geometry-consistent reference trajectory for a scene's fragments, made from their recorded poses.

Kitchen's recorded poses (each fragment's ``cloud_bin_k.info.txt`` base pose, fragment -> world,
the same transforms as the benchmark's ``gt.log``) are not exact at the centimetre level. The
reference refines them with geometry only, starting from them: every pair ``i < j`` whose overlap
under the recorded pose is at least ``--min-overlap`` (the share of fragment i's points within
``--overlap-distance`` of fragment j, the benchmark's ``gt_overlap.log`` measure, on the voxel
clouds) is registered by point-to-plane ICP from the recorded relative pose (``--icp`` distances in
turn, on ``--voxel`` clouds), gets Open3D's information matrix at the last distance, and becomes a
pose-graph edge (odometry between neighbours ``j = i + 1``, an uncertain loop closure otherwise).
Open3D's ``global_optimization`` (Levenberg-Marquardt, pruning 0.25, reference node 0, Open3D's
recipe's loop-closure preference for fragments, ``--preference-loop-closure``) gives the reference. Writes ``OUT/trajectory.log`` (fragment k -> fragment 0) and
``OUT/reference.json`` (settings, every pair's overlap and ICP move, the share of points within
1 cm before and after ICP, kept edges, and how far the recorded poses lie from the reference).

    python -m benchmarks.reconstruct_reference /work/redkitchen-fused/7-scenes-redkitchen --out /work/runs3/a3/reference

The optimisation is the reconstruction's own (:func:`mvdesc.reconstruct.posegraph.optimise`: initial
poses from a spanning tree of the edges, odometry first, which lies within centimetres of the
recorded poses). The fragment helpers here are shared with :mod:`benchmarks.reconstruct_open3d`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine
from mvdesc._open3d import open3d, point_cloud
from mvdesc.evaluation.trajectory import compute_poses_from_world, compute_relative_pose, compute_trajectory_errors
from mvdesc.executors import pin_threads
from mvdesc.io import read_cloud
from mvdesc.io.atomic import write_text
from mvdesc.reconstruct import ReconstructOptions
from mvdesc.reconstruct.outputs import write_trajectory
from mvdesc.reconstruct.posegraph import Edge, optimise
from mvdesc.registration.pose_errors import rotation_error_deg, translation_error
from mvdesc.threedmatch import fragments_in, read_info

GRAPH = ReconstructOptions()  # the reconstruction's pruning threshold
# Open3D's reconstruction recipe's preference for fragment-level loop closures (the reference's all
# start from the recorded poses, so none is an outlier to prune)
PREFERENCE_LOOP_CLOSURE = 5.0


def fragment_files(folder: Path, fragments: list[int] | None = None) -> dict[int, Path]:
    """``{k: cloud_bin_k file}`` of the folder, restricted to ``fragments`` when given."""
    files = fragments_in(folder)
    if fragments is not None:
        missing = sorted(set(fragments) - set(files))
        if missing:
            sys.exit(f"error: {folder}: no cloud_bin file for fragments {missing}")
        files = {k: files[k] for k in fragments}
    if len(files) < 2:
        sys.exit(f"error: {folder}: need at least two fragments, found {len(files)}")
    return files


def load_voxel_clouds(files: dict[int, Path], voxel: float):
    """``{k: Open3D cloud}``: each fragment read by the library's reader, downsampled to ``voxel``
    (metres) and given normals from a ``2 voxel`` radius (30 neighbours), as Open3D's recipe does."""
    o3d = open3d()
    out = {}
    for k, path in files.items():
        down = point_cloud(read_cloud(path).points).voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        out[k] = down
    return out


def recorded_poses(files: dict[int, Path]) -> dict[int, np.ndarray]:
    """``{k: P_k}`` (4, 4): the recorded base poses (``cloud_bin_k.info.txt``) in the first fragment's frame."""
    return compute_poses_from_world({k: read_info(p.with_name(p.name.rsplit(".", 1)[0] + ".info.txt"))["base_pose"]
                                     for k, p in files.items()}, anchor=min(files))


def share_within(source, target, transform: np.ndarray, distance: float) -> float:
    """Share of ``source``'s points that lie within ``distance`` of ``target`` once moved by ``transform``
    (4, 4, source -> target)."""
    moved = point_cloud(np.asarray(source.points) @ transform[:3, :3].T + transform[:3, 3])
    return float(np.mean(np.asarray(moved.compute_point_cloud_distance(target)) <= distance))


def point_to_plane_icp(source, target, start: np.ndarray, distances: list[float], iterations: int = 50) -> np.ndarray:
    """Point-to-plane ICP of ``source`` onto ``target`` (normals on both) from ``start`` (4, 4),
    at each correspondence distance in turn (metres). Returns the transform (4, 4, source -> target)."""
    reg = open3d().pipelines.registration
    transform = np.asarray(start, dtype=np.float64)
    for d in distances:
        transform = np.asarray(reg.registration_icp(
            source, target, d, transform, reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=iterations)).transformation).copy()
    return transform


def information_matrix(source, target, transform: np.ndarray, distance: float) -> np.ndarray:
    """Open3D's 6x6 information matrix of the correspondences within ``distance`` under ``transform``."""
    reg = open3d().pipelines.registration
    return np.asarray(reg.get_information_matrix_from_point_clouds(source, target, distance, transform)).copy()


def pose_move(a: np.ndarray, b: np.ndarray) -> dict:
    """How far transform ``b`` is from ``a``: translation (cm) and rotation (degrees)."""
    return {"move_cm": round(100 * translation_error(b, a), 3), "move_deg": round(rotation_error_deg(b, a), 3)}


def build_reference(clouds: dict, recorded: dict[int, np.ndarray], args) -> dict:
    """Register the overlapping pairs from their recorded poses and optimise the graph; returns the
    reference poses, the edges and each pair's figures."""
    ks = sorted(clouds)
    edges, pairs = [], []
    for a, i in enumerate(ks):
        for j in ks[a + 1:]:
            start = compute_relative_pose(recorded, i, j)
            overlap = share_within(clouds[i], clouds[j], np.linalg.inv(start), args.overlap_distance)
            row = {"i": i, "j": j, "overlap": round(overlap, 4)}
            pairs.append(row)
            if overlap < args.min_overlap:
                continue
            refined = point_to_plane_icp(clouds[j], clouds[i], start, args.icp)
            row.update(pose_move(start, refined))
            row["within_1cm_before"] = round(share_within(clouds[j], clouds[i], start, 0.01), 4)
            row["within_1cm_after"] = round(share_within(clouds[j], clouds[i], refined, 0.01), 4)
            info = information_matrix(clouds[j], clouds[i], refined, args.icp[-1])
            edges.append(Edge(ks.index(i), ks.index(j), refined, info, odometry=j == i + 1, confidence=overlap))
    restore = pin_threads(1)  # Open3D's optimisation sums in thread order
    try:
        graph = optimise(len(ks), edges, args.icp[-1], GRAPH.edge_prune_threshold, args.preference_loop_closure)
    finally:
        restore()
    if graph.unplaced:
        sys.exit(f"error: the reference leaves fragments unplaced: {graph.unplaced}")
    poses = {ks[n]: p for n, p in graph.poses.items()}
    kept_pairs = {(ks[e.i], ks[e.j]): bool(k) for e, k in zip(edges, graph.kept)}
    for row in pairs:
        if (row["i"], row["j"]) in kept_pairs:
            row["kept"] = kept_pairs[(row["i"], row["j"])]
    return {"poses": poses, "pairs": pairs, "edges": len(edges), "kept": int(sum(kept_pairs.values()))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fragments", type=Path, help="a scene folder of cloud_bin_k files with their .info.txt poses")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--only", default=None, help="fragment indices, e.g. 0-18 (default: all)")
    ap.add_argument("--voxel", type=float, default=0.02)
    ap.add_argument("--icp", default="0.03,0.015", help="ICP correspondence distances in turn (m)")
    ap.add_argument("--min-overlap", type=float, default=0.3)
    ap.add_argument("--overlap-distance", type=float, default=0.05)
    ap.add_argument("--preference-loop-closure", type=float, default=PREFERENCE_LOOP_CLOSURE)
    args = ap.parse_args()
    args.icp = [float(v) for v in args.icp.split(",")]
    only = None
    if args.only:
        from mvdesc.threedmatch import parse_fragments
        only = parse_fragments(args.only)
    t0 = time.perf_counter()
    files = fragment_files(args.fragments, only)
    recorded = recorded_poses(files)
    clouds = load_voxel_clouds(files, args.voxel)
    ref = build_reference(clouds, recorded, args)
    err = compute_trajectory_errors(recorded, ref["poses"])
    consecutive = [r for r in ref["pairs"] if r["j"] == r["i"] + 1 and "move_cm" in r]
    args.out.mkdir(parents=True, exist_ok=True)
    write_trajectory(args.out / "trajectory.log", ref["poses"], len(ref["poses"]))
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    payload = {"machine": machine(), "settings": settings, "seconds": round(time.perf_counter() - t0, 1),
               "fragments": sorted(files), "edges": ref["edges"], "kept": ref["kept"],
               "recorded_vs_reference": err.to_dict(), "pairs": ref["pairs"]}
    write_text(args.out / "reference.json", json.dumps(payload, indent=2) + "\n")
    print(f"{len(files)} fragments, {ref['edges']} pairs at >= {args.min_overlap:.0%} overlap, {ref['kept']} kept by the optimisation")
    if consecutive:
        moves = [r["move_cm"] for r in consecutive]
        degs = [r["move_deg"] for r in consecutive]
        print(f"consecutive pairs: ICP moves the recorded pose {min(moves):.1f}-{max(moves):.1f} cm, {min(degs):.2f}-{max(degs):.2f} deg; "
              f"points within 1 cm {np.mean([r['within_1cm_before'] for r in consecutive]):.2f} -> "
              f"{np.mean([r['within_1cm_after'] for r in consecutive]):.2f} (mean, {args.voxel * 100:g} cm voxels)")
    print(f"recorded poses vs the reference: position RMSE {100 * err.position_rmse_m:.2f} cm, largest {100 * err.position_max_m:.2f} cm; "
          f"rotation RMSE {err.rotation_rmse_deg:.2f} deg, largest {err.rotation_max_deg:.2f} deg")
    print(f"wrote {args.out / 'trajectory.log'} and {args.out / 'reference.json'}")


if __name__ == "__main__":
    main()
