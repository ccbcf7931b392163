"""Prototype measurement for issue 20's rotation target: a keypoint frame taken from the data
instead of the cloud's y axis, with the weights as they are.

Today every keypoint's frame (the viewpoints' azimuth and the cameras' roll) follows the
checkpoint's ``up`` vector in the cloud's own frame, (0, -1, 0): consistent across upright scans,
arbitrary across rotated ones. The prototype replaces ``up`` per keypoint by the major axis of
the drawn points within ``--radius`` of the keypoint, projected on its tangent plane (PCA), its
sign turned toward the side most of those points lie on (as SHOT's frame does). It is patched in
here, not part of ``describe()``: this script measures whether the change is worth making and
training with.

Runs the 3DMatch protocol on the held-out simulated rooms that ``benchmarks/heldout_synth.py``
makes (``OUT/data`` of that script; never trained or validated on), plain and rotated, today's
frame and the prototype's, on the same seeded keypoints:

    python benchmarks/local_frame.py --data /work/heldout/data --out /work/exp/frame --radius 0.3

``--benchmark 3DMatch --gt-root ../shared/data/3dmatch/benchmarks/3DMatch --keypoints 1000`` on the
fused Kitchen fragments gives the same rows there (the benchmark's seeded keypoints files).

Prints one row per (variant, frame) and writes them to OUT/local_frame.json.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).parent))
import mvdesc.inference as inference  # noqa: E402
from common import print_table, write_json  # noqa: E402
from mvdesc.checkpoint import load_model  # noqa: E402
from mvdesc.evaluation import EvalConfig, Variant, evaluate  # noqa: E402
from mvdesc.evaluation.methods import MVDescDescriber  # noqa: E402
from mvdesc.inference import DescribeOptions  # noqa: E402
from mvdesc.render import renderer as renderer_module  # noqa: E402
from mvdesc.render.cameras import camera_matrices, spherical_to_local  # noqa: E402


def tangent_axes(points: np.ndarray, tree: cKDTree, centres: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """(B, 3) unit tangent axes at ``centres`` (B, 3) with unit ``normals`` (B, 3): the major
    axis of the ``points`` within ``radius`` (m), projected on the tangent plane, signed toward
    the side with the larger sum of projections. Fewer than 3 neighbours: n x (1, 0, 0)."""
    out = np.zeros_like(centres)
    for b, near in enumerate(tree.query_ball_point(centres, radius)):
        q = points[near] - centres[b]
        q = q - np.outer(q @ normals[b], normals[b])
        if len(q) < 3:
            out[b] = np.cross(normals[b], [1.0, 0.0, 0.0])
            continue
        axis = np.linalg.eigh(q.T @ q)[1][:, 2]
        out[b] = axis if (q @ axis).sum() >= 0 else -axis
    return out


@contextlib.contextmanager
def local_frame(radius: float):
    """Within the block, ``describe()`` renders every keypoint in its data-derived frame."""
    drawn = {}
    real_view_input = inference.view_input
    real_cameras = renderer_module.MultiViewRenderer.camera_matrices

    def view_input(*args, **kwargs):
        vi = real_view_input(*args, **kwargs)
        drawn["points"] = vi.points.astype(np.float64)
        drawn["tree"] = cKDTree(drawn["points"])
        return vi

    def cameras(self, centers, normals, dist_factor=1.0):
        rho, phi, theta = self.clamped_viewpoints()
        eye_local = spherical_to_local(rho * dist_factor, phi, theta).to(centers.dtype)
        c = centers.detach().cpu().numpy().astype(np.float64)
        n = normals.detach().cpu().numpy().astype(np.float64)
        ups = torch.from_numpy(tangent_axes(drawn["points"], drawn["tree"], c, n, radius)).to(centers.dtype)
        return torch.cat([camera_matrices(centers[b:b + 1], normals[b:b + 1].to(centers.dtype), eye_local, ups[b],
                                          self.proj_mat) for b in range(len(centers))], 0)

    inference.view_input = view_input
    renderer_module.MultiViewRenderer.camera_matrices = cameras
    try:
        yield
    finally:
        inference.view_input = real_view_input
        renderer_module.MultiViewRenderer.camera_matrices = real_cameras


class LocalFrameDescriber(MVDescDescriber):
    radius: float = 0.3

    @property
    def key(self) -> str:
        return f"{super().key}-localframe{self.radius:g}"

    def describe(self, cloud, keypoints, stats):
        with local_frame(self.radius):
            return super().describe(cloud, keypoints, stats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the held-out rooms (benchmarks/heldout_synth.py's OUT/data)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--checkpoint", default="model/mvdesc/weights/default.safetensors")
    ap.add_argument("--radius", type=float, default=0.3, help="the prototype frame's neighbourhood (m)")
    ap.add_argument("--keypoints", type=int, default=250)
    ap.add_argument("--benchmark", default="custom", help="a 3DMatch-protocol benchmark name (with --gt-root)")
    ap.add_argument("--gt-root", default=None, help="gt.log / gt.info root when not beside the fragments")
    args = ap.parse_args()
    lm = load_model(args.checkpoint)
    today = MVDescDescriber(lm, DescribeOptions(), name="cloud y axis (today)")
    proto = LocalFrameDescriber(lm, DescribeOptions(), name=f"local frame, {args.radius:g} m")
    proto.radius = args.radius
    rows = []
    for vname, variant in (("plain", Variant()), ("rotated", Variant("rotated", seed=0))):
        for d in (today, proto):
            t0 = time.perf_counter()
            cfg = EvalConfig(benchmark=args.benchmark, keypoints=args.keypoints, variant=variant, gt_root=args.gt_root)
            res = evaluate(args.data, [d], cfg, Path(args.out) / f"{vname}-{d.key}")
            m = res["methods"][d.name]["average"]
            rows.append({"variant": vname, "frame": d.name, "pairs": m["pairs"], "FMR .05": round(100 * m["fmr_0.05"], 1),
                         "FMR .2": round(100 * m["fmr_0.2"], 1), "IR": round(100 * m["inlier_ratio"], 1),
                         "success": round(100 * m["success_all_pairs"], 1),
                         "RR": round(100 * m["registration_recall"], 1) if m.get("registration_recall") is not None else None,
                         "s": round(time.perf_counter() - t0)})
            print(rows[-1], file=sys.stderr, flush=True)
    print_table(rows, list(rows[0]))
    write_json(Path(args.out) / "local_frame.json", {"checkpoint": lm.model_id, "radius": args.radius,
                                                     "keypoints": args.keypoints, "rows": rows})


if __name__ == "__main__":
    main()
