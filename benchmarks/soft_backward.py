"""Per-keypoint cost of the renderer's forward and soft backward on a real fragment.

Renders K keypoints (default 8) of the shared 258k-point redkitchen fragment cloud_bin_0 with
the published viewpoints, takes the incoming image gradient from the published network (a
seeded random linear loss on the descriptors), and times, all in one run:

* forward: the hard z-buffer render (numba), per keypoint;
* backward "before": the torch soft VJP (mvdesc.render.soft.soft_vjp, the reference path)
  on the first R keypoints (default 1; by far the slowest phase);
* backward "after": the compiled kernel (mvdesc.render.soft_kernel.soft_vjp_numba), whole cloud,
  and with each backward-only training crop radius given (``--crops``);
* the chain from the MVP gradient to the viewpoint parameters (autograd, per keypoint).

It checks the compiled VJP against the reference on the R keypoints (relative max difference
of the (M, 4, 4) gradients) and, for every crop and every experimental truncation
(``--truncations``), reports the viewpoint gradient's difference
from the uncropped one (relative L2 norm and cosine over all rho, phi, theta, up components).
Memory: the peak resident set growth during each phase (Linux VmHWM, reset before the phase).

usage: python -m benchmarks.soft_backward [--checkpoint ../shared/weights/mvdesc-3dmatch]
       [--keypoints 8] [--reference-keypoints 1] [--crops 0.3,0.6,1.0] [--truncations 20,35]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import print_table, write_json
from mvdesc.checkpoint import load_model
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.normals import with_normals
from mvdesc.render.rasterize import render_numba
from mvdesc.render.soft import soft_vjp
from mvdesc.render.soft_kernel import soft_vjp_numba

PARAMS = ("rho", "phi", "theta", "up")


def peak_rss_reset() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def peak_rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def measured(fn):
    """(result, seconds, peak RSS growth in MB) of one call."""
    peak_rss_reset()
    base = rss_mb()
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t, peak_rss_mb() - base


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="../shared/weights/mvdesc-3dmatch")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=8)
    ap.add_argument("--reference-keypoints", type=int, default=1)
    ap.add_argument("--crops", default="0.3,0.6,1.0", help="backward-only crop radii in metres ('' for none)")
    ap.add_argument("--truncations", default="20,35",
                    help="sigmoid-argument cuts to measure (pairs with (r^2 - d^2)/sigma^2 < -cut dropped)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/soft_backward.json")
    args = ap.parse_args()

    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    cloud = with_normals(read_cloud(folder / "cloud_bin_0.ply"))
    kp = read_keypoints(folder / "cloud_bin_0.keypoints.txt")[: args.keypoints]
    model = load_model(args.checkpoint).model
    ren = model.renderer
    pts = torch.from_numpy(cloud.points)
    nrm = torch.from_numpy(cloud.normals)
    radii = torch.full((len(pts),), model.cfg.default_radius)
    world_r = radii * ren.cfg.radius_ratio
    idx = torch.from_numpy(kp)
    k, v = len(kp), ren.num_views
    centers, normals = pts[idx], nrm[idx]
    cfg = ren.soft_settings()
    s = cfg.image_size

    mvp = ren.camera_matrices(centers, normals, model.cfg.dist_factor).reshape(-1, 4, 4)  # graph to the params
    mvp_d = mvp.detach()

    def forward():
        return render_numba(pts, world_r, mvp_d, s, cfg.znear, cfg.zfar, cfg.tan_half_fov)

    forward()  # compile / warm up
    images, t_fwd, mem_fwd = measured(forward)

    # the incoming gradient: a seeded random linear loss on the published network's descriptors
    gen = torch.Generator().manual_seed(args.seed)
    leaf = images.view(k, v, s, s).clone().requires_grad_(True)
    desc = model.embed_views(leaf)
    (desc * torch.randn(desc.shape, generator=gen)).sum().backward()
    grad_image = leaf.grad.reshape(-1, s, s)

    soft_vjp_numba(mvp_d[:1], pts, world_r, grad_image[:1], cfg)  # compile / warm up
    fast, t_fast, mem_fast = measured(lambda: soft_vjp_numba(mvp_d, pts, world_r, grad_image, cfg))

    def chain(grad_mvp):
        params = [getattr(ren, p) for p in PARAMS]
        grads = torch.autograd.grad(mvp, params, grad_mvp, retain_graph=True)
        return torch.cat([g.flatten() for g in grads]).double()

    chain(fast)  # warm up
    vp_whole, t_chain, _ = measured(lambda: chain(fast))

    rows = [
        {"phase": "forward (hard, numba)", "s_per_keypoint": t_fwd / k, "peak_rss_mb": mem_fwd},
        {"phase": "backward after (compiled, whole cloud)", "s_per_keypoint": t_fast / k, "peak_rss_mb": mem_fast},
        {"phase": "chain MVP -> viewpoints (autograd)", "s_per_keypoint": t_chain / k, "peak_rss_mb": ""},
    ]
    result = {"keypoints": k, "views": v, "points": int(len(pts)), "image_size": s,
              "numba_threads": __import__("numba").get_num_threads(), "torch_threads": torch.get_num_threads()}

    nr = min(args.reference_keypoints, k)
    if nr > 0:
        sl = slice(0, nr * v)
        ref, t_ref, mem_ref = measured(lambda: soft_vjp(mvp_d[sl], pts, world_r, grad_image[sl], cfg))
        diff = float((fast[sl] - ref).abs().max() / ref.abs().max())
        rows.insert(1, {"phase": "backward before (torch reference)", "s_per_keypoint": t_ref / nr,
                        "peak_rss_mb": mem_ref})
        result.update(reference_keypoints=nr, speedup=(t_ref / nr) / (t_fast / k),
                      compiled_vs_reference_max_rel_diff=diff)

    crops = []
    for radius in [float(x) for x in args.crops.split(",") if x.strip()]:
        ccfg = dataclasses.replace(cfg, crop_radius=radius)
        cropped, t_crop, mem_crop = measured(
            lambda ccfg=ccfg: soft_vjp_numba(mvp_d, pts, world_r, grad_image, ccfg, centers))
        vp = chain(cropped)
        rel = float((vp - vp_whole).norm() / vp_whole.norm())
        cos = float(torch.nn.functional.cosine_similarity(vp, vp_whole, dim=0))
        kept = float(np.mean([int(((pts - c) ** 2).sum(1).le(radius * radius).sum()) for c in centers]))
        crops.append({"radius_m": radius, "s_per_keypoint": t_crop / k, "points_kept_mean": kept,
                      "grad_rel_l2_diff": rel, "grad_cosine": cos, "peak_rss_mb": mem_crop})
        rows.append({"phase": f"backward after, crop {radius} m", "s_per_keypoint": t_crop / k,
                     "peak_rss_mb": mem_crop})
    result["crops"] = crops

    truncs = []
    for cut in [float(x) for x in args.truncations.split(",") if x.strip()]:
        tcfg = dataclasses.replace(cfg, truncate=cut)
        trunc, t_trunc, _ = measured(lambda tcfg=tcfg: soft_vjp_numba(mvp_d, pts, world_r, grad_image, tcfg))
        vp = chain(trunc)
        truncs.append({"truncate": cut, "s_per_keypoint": t_trunc / k,
                       "grad_rel_l2_diff": float((vp - vp_whole).norm() / vp_whole.norm()),
                       "grad_cosine": float(torch.nn.functional.cosine_similarity(vp, vp_whole, dim=0))})
        rows.append({"phase": f"backward after, truncate {cut:g}", "s_per_keypoint": t_trunc / k, "peak_rss_mb": ""})
    result["truncations"] = truncs
    result["phases"] = rows

    table = [{"phase": r["phase"], "s_per_keypoint": f"{r['s_per_keypoint']:.3f}",
              "peak_rss_mb": f"{r['peak_rss_mb']:.0f}" if isinstance(r["peak_rss_mb"], float) else ""} for r in rows]
    print_table(table, ["phase", "s_per_keypoint", "peak_rss_mb"])
    if crops:
        print()
        print_table([{kk: (f"{vv:.4g}" if isinstance(vv, float) else vv) for kk, vv in c.items()} for c in crops],
                    ["radius_m", "s_per_keypoint", "points_kept_mean", "grad_rel_l2_diff", "grad_cosine"])
    if truncs:
        print()
        print_table([{kk: (f"{vv:.4g}" if isinstance(vv, float) else vv) for kk, vv in c.items()} for c in truncs],
                    ["truncate", "s_per_keypoint", "grad_rel_l2_diff", "grad_cosine"])
    for key in ("speedup", "compiled_vs_reference_max_rel_diff"):
        if key in result:
            print(f"{key}: {result[key]:.3g}")
    write_json(args.out, result)


if __name__ == "__main__":
    main()
