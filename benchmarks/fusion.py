"""Fusion speed and agreement on the real redkitchen frames (mvdesc.fusion, the benchmark's recipe).

For each fragment asked for: wall and CPU seconds of ``fuse_fragment`` on the 500^3 grid x 50
frames (the frames already in memory), the point count, and a spot check against the independent
torch implementation of the recipe (run on the CPU) on a few z-slices: the share of voxels in
those slices on which both agree. Fragment 0 is also compared with the official file.

usage: python -m benchmarks.fusion --shared ../shared [--fragments 0,4,5] [--check-slices 12] [--fused DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks.common import print_table, write_json
from mvdesc.fusion import FusionParams, fuse_fragment, load_fragment_frames
from mvdesc.fusion.kernels import fuse_torch
from mvdesc.io import read_cloud
from mvdesc.io.rgbd import plan_fragments, read_intrinsics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--fragments", default="0")
    ap.add_argument("--check-slices", type=int, default=12, help="z-slices spot-checked with the torch kernel (0: none)")
    ap.add_argument("--fused", default=None, help="Check these already fused fragments (DIR/cloud_bin_k.ply) instead of timing a fusion")
    ap.add_argument("--out", default="benchmarks/results/fusion.json")
    args = ap.parse_args()
    scene = Path(args.shared) / "data/3dmatch/rgbd/7-scenes-redkitchen"
    official = Path(args.shared) / "data/3dmatch/official/7-scenes-redkitchen/cloud_bin_0.ply"
    params = FusionParams()
    k_mat = read_intrinsics(scene)
    plans = {p.index: p for p in plan_fragments(scene)}
    fuse_fragment([np.zeros((4, 4), np.float32)], np.eye(4)[None], k_mat, FusionParams(grid=(8, 8, 8)))  # compile
    rows = []
    for k in (int(v) for v in args.fragments.split(",")):
        depths, cam2base, _ = load_fragment_frames(plans[k], params)
        if args.fused:
            pts = read_cloud(Path(args.fused) / f"cloud_bin_{k}.ply").points
            row = {"fragment": k, "points": len(pts), "source": args.fused}
        else:
            t, c = time.perf_counter(), time.process_time()
            pts = fuse_fragment(depths, cam2base, k_mat, params)
            row = {"fragment": k, "points": len(pts), "wall_s": round(time.perf_counter() - t, 1),
                   "cpu_s": round(time.process_time() - c, 1)}
        if args.check_slices:
            nz, ny, nx = params.grid[::-1]
            zs = np.linspace(0, nz - 1, args.check_slices).round().astype(int)
            c2b = np.ascontiguousarray(cam2base[:, :3, :4].reshape(len(depths), 12), dtype=np.float32)
            intr = np.array([k_mat[0, 0], k_mat[1, 1], k_mat[0, 2], k_mat[1, 2]], np.float32)
            ref = fuse_torch(np.stack(depths), c2b, intr, params, "cpu", z_slices=zs)[zs]
            idx = np.rint((pts - np.asarray(params.origin, np.float32)) / np.float32(params.voxel_size)).astype(int)
            ours = np.zeros((nz, ny, nx), np.uint8)
            ours[idx[:, 2], idx[:, 1], idx[:, 0]] = 1
            ours = ours[zs]
            both = int((ref & ours).sum())
            row["slices_checked"] = len(zs)
            row["torch_points_in_slices"] = int(ref.sum())
            row["agreement"] = f"{100 * both / max(int(ref.sum()), int(ours.sum()), 1):.3f} %"
        if k == 0 and official.is_file():
            off = read_cloud(official).points
            row["official_points"] = len(off)
            row["max_diff_official_m"] = float(np.abs(off - pts).max()) if off.shape == pts.shape else None
        rows.append(row)
        print(row, flush=True)
    cols = ["fragment", "points", "wall_s", "cpu_s", "slices_checked", "torch_points_in_slices", "agreement",
            "official_points", "max_diff_official_m"]
    print_table(rows, cols)
    write_json(args.out, {"params": params.to_dict(), "rows": rows})


if __name__ == "__main__":
    main()
