"""Published weights vs Open3D FPFH on the shared 3DMatch redkitchen pair.

First N keypoints (default 500) of each fragment's keypoint file, fp32, whole-cloud rendering,
30-NN normals facing the origin. For each descriptor: mutual nearest-neighbour matches, correct
matches (|p - T q| < 0.10 m with gt.log's T), inlier ratio, and RANSAC registration error.

usage: python -m benchmarks.redkitchen_pair --checkpoint ../shared/weights/mvdesc-3dmatch [--keypoints 500]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from benchmarks.common import print_table, write_json
from mvdesc.baselines import fpfh
from mvdesc.checkpoint import load_model
from mvdesc.inference import DescribeStats, describe
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.ops.normals import with_normals
from mvdesc.registration import (
    RansacOptions,
    mutual_matches,
    register,
    residuals,
    rotation_error_deg,
    translation_error,
)
from mvdesc.threedmatch import read_gt_log

TAU1 = 0.10


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=500)
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/redkitchen_pair.json")
    args = ap.parse_args()

    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    truth = read_gt_log(folder / "gt.log")[(0, 1)]
    clouds = [with_normals(read_cloud(folder / f"cloud_bin_{i}.ply")) for i in (0, 1)]
    # the first N of each keypoint file, each index once (the files repeat a few; describe() refuses repeats)
    kps = [unique_keypoints(read_keypoints(folder / f"cloud_bin_{i}.keypoints.txt")[: args.keypoints]) for i in (0, 1)]
    model = load_model(args.checkpoint)

    rows = []
    for name in ("mvdesc", "fpfh"):
        t0 = time.perf_counter()
        stats = DescribeStats()
        if name == "mvdesc":
            desc = [describe(c, k, model, precision=args.precision, stats=stats) for c, k in zip(clouds, kps)]
        else:
            desc = [fpfh(c, k) for c, k in zip(clouds, kps)]
        secs = time.perf_counter() - t0
        src, tgt = clouds[1].points[kps[1]], clouds[0].points[kps[0]]  # source = 1, target = 0
        corr = mutual_matches(desc[1], desc[0])
        res = residuals(src, tgt, corr, truth)
        # the protocol: RANSAC alone
        reg = register(src, tgt, desc[1], desc[0], RansacOptions(seed=args.seed, estimator="ransac", candidates="mutual"), rule=None)
        rows.append({
            "descriptor": name if name == "fpfh" else f"mvdesc ({model.model_id}, {args.precision})",
            "keypoints": f"{len(kps[0])}+{len(kps[1])}",
            "mutual": len(corr),
            "correct": int((res < TAU1).sum()),
            "inlier_ratio": round(float((res < TAU1).mean()) if len(corr) else 0.0, 4),
            "rot_err_deg": round(rotation_error_deg(reg.transformation, truth), 2),
            "trans_err_cm": round(100 * translation_error(reg.transformation, truth), 1),
            "ms_per_keypoint": round(1000 * secs / (len(kps[0]) + len(kps[1])), 1),
        })
    print_table(rows, list(rows[0]))
    write_json(args.out, {"benchmark": "redkitchen_pair", "args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
