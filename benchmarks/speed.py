"""Per-keypoint cost of whole-cloud rendering and of the network, beside Open3D FPFH.

Renders K keypoints (default 32) of the shared 258k-point fragment cloud_bin_0 with each
rasteriser backend, runs the CNN in fp32 and bf16, and times FPFH on the same keypoints, all in
one run. Prints a table and writes JSON.

usage: python benchmarks/speed.py --checkpoint ../shared/weights/mvdesc-3dmatch [--keypoints 32]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import print_table, write_json  # noqa: E402
from mvdesc.baselines import fpfh  # noqa: E402
from mvdesc.checkpoint import load_model  # noqa: E402
from mvdesc.cloud import read_cloud, read_keypoints, with_normals  # noqa: E402


def timed(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--backends", default="numba,torch")
    ap.add_argument("--out", default="benchmarks/results/speed.json")
    args = ap.parse_args()

    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    cloud = with_normals(read_cloud(folder / "cloud_bin_0.ply"))
    kp = read_keypoints(folder / "cloud_bin_0.keypoints.txt")[: args.keypoints]
    net = load_model(args.checkpoint).model.eval()
    pts = torch.from_numpy(cloud.points)
    nrm = torch.from_numpy(cloud.normals)
    radii = torch.full((len(pts),), net.cfg.default_radius)
    idx = torch.from_numpy(kp)
    k = len(kp)
    rows = []
    with torch.inference_mode():
        net.render(pts, radii, pts[idx[:2]], nrm[idx[:2]])  # compile / warm up
        images = None
        for backend in args.backends.split(","):
            def run(backend=backend):
                nonlocal images
                images = net.render(pts, radii, pts[idx], nrm[idx], backend=backend)
            secs = timed(run, args.repeats)
            rows.append({"stage": f"render ({backend}, whole cloud, {len(pts)} points)", "ms_per_keypoint": round(1000 * secs / k, 1)})
        for precision in ("fp32", "bf16"):
            def cnn(precision=precision):
                if precision == "bf16":
                    with torch.autocast("cpu", dtype=torch.bfloat16):
                        net.embed_views(images)
                else:
                    net.embed_views(images)
            secs = timed(cnn, args.repeats)
            rows.append({"stage": f"network ({precision})", "ms_per_keypoint": round(1000 * secs / k, 1)})
    secs = timed(lambda: fpfh(cloud, kp), args.repeats)
    rows.append({"stage": "Open3D FPFH (same keypoints)", "ms_per_keypoint": round(1000 * secs / k, 1)})
    print(f"{k} keypoints, {torch.get_num_threads()} torch threads")
    print_table(rows, ["stage", "ms_per_keypoint"])
    write_json(args.out, {"benchmark": "speed", "args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
