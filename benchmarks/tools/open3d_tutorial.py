"""Open3D's global-registration tutorial pipeline as a user runs it, one process per registration:
read both clouds with Open3D, downsample on ``--voxel`` (2.5 cm) voxels, normals (radius 2 voxels,
30 neighbours), FPFH on every voxel (radius 5 voxels, 100 neighbours),
``registration_ransac_based_on_feature_matching`` with the mutual filter on (inlier distance 1.5
voxels, 3 points, edge-length 0.9 and distance checkers, 100 000 iterations, confidence 0.999, Open3D's
default threads, unseeded as in the tutorial), then point-to-plane ICP at 0.4 voxels.

ICP runs on the downsampled clouds: the tutorial refines on clouds that carry normals, and the
3DMatch fragments carry none, so the downsampled clouds (whose normals the pipeline has just
estimated) are the cheapest faithful choice. It imports nothing of mvdesc, so the process pays only
what a user's script pays. Prints one JSON line: the 4x4 transformation (source -> target), the
RANSAC one, fitness, and each stage's seconds.

usage: python benchmarks/tools/open3d_tutorial.py SOURCE.ply TARGET.ply [--voxel 0.025] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

T_START = time.perf_counter()

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source")
    ap.add_argument("target")
    ap.add_argument("--voxel", type=float, default=0.025)
    ap.add_argument("--iterations", type=int, default=100_000)
    ap.add_argument("--confidence", type=float, default=0.999)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    reg = o3d.pipelines.registration
    voxel = args.voxel
    t = {"import": time.perf_counter() - T_START}
    t0 = time.perf_counter()
    source, target = o3d.io.read_point_cloud(args.source), o3d.io.read_point_cloud(args.target)
    t["read"] = time.perf_counter() - t0

    def prepare(pcd):
        down = pcd.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        feat = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        return down, feat

    t0 = time.perf_counter()
    (src, src_f), (tgt, tgt_f) = prepare(source), prepare(target)
    t["features"] = time.perf_counter() - t0
    dist = 1.5 * voxel
    t0 = time.perf_counter()
    coarse = reg.registration_ransac_based_on_feature_matching(
        src, tgt, src_f, tgt_f, True, dist, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(args.iterations, args.confidence))
    t["ransac"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fine = reg.registration_icp(src, tgt, 0.4 * voxel, coarse.transformation, reg.TransformationEstimationPointToPlane())
    t["icp"] = time.perf_counter() - t0
    t["total"] = time.perf_counter() - T_START
    out = {"transformation": np.asarray(fine.transformation).tolist(), "ransac": np.asarray(coarse.transformation).tolist(),
           "fitness": float(fine.fitness), "inlier_rmse": float(fine.inlier_rmse), "source_voxels": len(src.points),
           "target_voxels": len(tgt.points), "threads": o3d.utility.get_max_threads() if hasattr(o3d.utility, "get_max_threads") else None,
           "timing_s": {k: round(v, 4) for k, v in t.items()}}
    text = json.dumps(out)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
