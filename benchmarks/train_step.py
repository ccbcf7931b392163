"""One training step on the real redkitchen fragment pair: time per stage and peak memory.

A step is what ``mvdesc train`` does per iteration (the same helpers): ``--pairs`` (24)
matching point pairs sampled in the overlap of fragments 0 and 1 (ground truth from gt.log),
both fragments rendered around them (hard forward over the whole 258k/269k-point clouds),
the 2 x 24 view stacks through the network, batch-hard triplet + range loss, the network's
backward, the renderer's soft backward, and both Adam steps (a renderer step, the figure the
target is about); then one network-only step (views rendered without a graph: 9 of every 10
steps of the published schedule) and the schedule's average. Stages are timed separately;
the first step (numba compilation, caches) is reported apart from the warm ones. Peak memory
is the process's resident high-water mark during the warm steps (Linux ``VmHWM``, reset before
them). CPU seconds (all threads) are reported beside the wall times: on a shared, loaded machine
they show the work a stage needs when wall times do not. This measures speed only: nothing is trained on the test scene.

``--crop-radius R`` also runs the step with the training-time crop and reports how far its
gradients are from the whole-cloud ones (relative L2 error and cosine, viewpoints and network).

usage: python -m benchmarks.train_step [--pairs 24] [--repeats 2] [--precision fp32|bf16]
       [--crop-radius 0] [--checkpoint CKPT] [--out benchmarks/results/train_step.json]
Target: at most 10 s per 24-pair step on the project's 2-core CPU.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import print_table, write_json
from mvdesc.checkpoint import load_model
from mvdesc.losses import descriptor_loss, viewpoint_range_loss
from mvdesc.threedmatch import read_gt_log
from mvdesc.training import load_config
from mvdesc.training import loop as L
from mvdesc.training.pairs import FragmentStore, PairRecord, match_candidates


def reset_peak_rss() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def step(model, opts, batch: L.Batch, cfg, device, times: dict, renderer_grad: bool = True) -> dict[str, torch.Tensor]:
    """One training step, stage by stage; returns this step's gradients (before the optimizers).
    ``renderer_grad``: a renderer step (soft backward, range loss, renderer Adam) or a network-only one."""
    cpu = [time.process_time()]

    def mark(name, t0):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t1 = time.perf_counter()
        c1 = time.process_time()
        times[name] = times.get(name, 0.0) + t1 - t0
        times.setdefault("cpu", {})[name] = times.get("cpu", {}).get(name, 0.0) + c1 - cpu[0]
        cpu[0] = c1
        return t1

    for opt in opts.values():
        opt.zero_grad(set_to_none=True)
    t = time.perf_counter()
    with torch.set_grad_enabled(renderer_grad):
        img_i = L.render_views(model, batch.frag_i, batch.rows[:, 0], cfg, device)
        img_j = L.render_views(model, batch.frag_j, batch.rows[:, 1], cfg, device)
    t = mark("render forward (hard, both fragments)", t)
    views = torch.cat((img_i, img_j)).detach().requires_grad_(True)
    desc = L.embed(model, views, cfg, device)
    t = mark("network forward", t)
    n = len(img_i)
    loss = descriptor_loss(cfg.loss, desc[:n], desc[n:], cfg.margin, cfg.temperature)
    if renderer_grad:
        loss = loss + cfg.range_weight * viewpoint_range_loss(model.renderer)
    loss.backward()
    t = mark("loss + network backward", t)
    if renderer_grad:
        torch.cat((img_i, img_j)).backward(views.grad)
        t = mark("renderer backward (soft)", t)
    grads = {k: p.grad.detach().clone() for k, p in model.named_parameters() if p.grad is not None}
    for name, opt in opts.items():
        if renderer_grad or name == "net":
            opt.step()
    mark("optimizer steps", t)
    return grads


def compare(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], renderer: bool) -> dict:
    """Relative L2 error and cosine of gradients ``b`` against ``a`` (renderer's or the network's)."""
    keys = [k for k in a if k.startswith("renderer.") == renderer]
    x = torch.cat([a[k].reshape(-1).double() for k in keys])
    y = torch.cat([b[k].reshape(-1).double() for k in keys])
    return {"relative_l2": float((x - y).norm() / x.norm().clamp_min(1e-30)),
            "cosine": float(x @ y / (x.norm() * y.norm()).clamp_min(1e-30))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--config", default=None, help="a training config (e.g. configs/synth-cpu.toml: its model, loss, "
                                                   "canonical sampling; default: the published setup)")
    ap.add_argument("--pairs", type=int, default=None, help="point pairs per step (default: the config's)")
    ap.add_argument("--repeats", type=int, default=2, help="steps timed (the first is reported apart)")
    ap.add_argument("--precision", default="fp32", choices=("fp32", "bf16"))
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    ap.add_argument("--crop-radius", type=float, default=0.0)
    ap.add_argument("--checkpoint", default=None, help="start from these weights (default: random init, seed 0)")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--compile", action="store_true", help="torch.compile the network (the first step pays the compile)")
    ap.add_argument("--out", default="benchmarks/results/train_step.json")
    args = ap.parse_args()
    frag_dir = Path(args.shared) / "data" / "3dmatch" / "fragments" / "7-scenes-redkitchen"
    if not (frag_dir / "gt.log").is_file():
        sys.exit(f"needs the shared redkitchen pair: {frag_dir} (set --shared)")
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    overrides = [f"precision=\"{args.precision}\"", f"device=\"{args.device}\"", f"compile={str(args.compile).lower()}"]
    overrides += [f"point_pairs={args.pairs}"] if args.pairs else []
    cfg = load_config(args.config, overrides)
    args.pairs = cfg.point_pairs
    t0 = time.perf_counter()
    store = FragmentStore(Path("out") / "bench-cache", cfg.knn, whole_normals=cfg.model.voxel_size == 0)
    fi = store.get("redkitchen", frag_dir / "cloud_bin_0.ply")
    fj = store.get("redkitchen", frag_dir / "cloud_bin_1.ply")
    truth = read_gt_log(frag_dir / "gt.log")[(0, 1)]
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    cands = match_candidates(cKDTree(fi.points), fj.points, truth, cfg.overlap_voxel, cfg.match_tolerance,
                             cfg.max_candidates, rng)
    pair = PairRecord("7-scenes-redkitchen", 0, 1, truth, 1.0, cands)
    prep_s = time.perf_counter() - t0
    if args.checkpoint:
        model = load_model(args.checkpoint, device=device).model.train()
    else:
        torch.manual_seed(0)
        model = L.MVDescModel(cfg.model).to(device).train()
    opts = L.make_optimizers(model, cfg)
    rows, first, warm = [], {}, {}
    peak = None
    for r in range(args.repeats):
        batch = L.Batch(pair, fi, fj, L.sample_point_pairs(cands, fi.points, args.pairs, cfg.min_separation,
                                                             np.random.default_rng([0, r])))
        if r == 1:
            reset_peak_rss()
            if device.type == "cuda":
                torch.cuda.reset_peak_memory_stats()
        grads = step(model, opts, batch, cfg, device, first if r == 0 else warm)
    peak = peak_rss_mb()
    net_only: dict = {}
    step(model, opts, batch, cfg, device, net_only, renderer_grad=False)
    n_warm = max(1, args.repeats - 1)
    cpu_first, cpu_warm, cpu_net = first.pop("cpu"), warm.pop("cpu", {}), net_only.pop("cpu")
    stages = list(first)
    for name in stages:
        rows.append({"stage": name, "first step (s)": f"{first[name]:.2f}",
                     "warm step (s)": f"{warm[name] / n_warm:.2f}" if warm else ""})
    total_first = sum(first.values())
    total_warm = sum(warm.values()) / n_warm if warm else None
    rows.append({"stage": "total", "first step (s)": f"{total_first:.2f}",
                 "warm step (s)": f"{total_warm:.2f}" if total_warm is not None else ""})
    for row in rows:
        name = row["stage"]
        value = sum(net_only.values()) if name == "total" else net_only.get(name)
        row["network-only step (s)"] = f"{value:.2f}" if value is not None else "-"
        c = sum(cpu_warm.values()) / n_warm if name == "total" else cpu_warm.get(name, 0.0) / n_warm
        c_net = sum(cpu_net.values()) if name == "total" else cpu_net.get(name)
        row["warm step CPU (s)"] = f"{c:.2f}" if cpu_warm else ""
        row["network-only CPU (s)"] = f"{c_net:.2f}" if c_net is not None else "-"
    every = cfg.renderer_every
    full = total_warm if total_warm is not None else total_first
    amortised = (full + (every - 1) * sum(net_only.values())) / every
    print(f"\nredkitchen fragments 0/1 ({len(fi.points)} / {len(fj.points)} points), {args.pairs} point pairs, "
          f"{args.precision}, {args.device}, crop {args.crop_radius or 'none'}, torch threads {torch.get_num_threads()}")
    print_table(rows, ["stage", "first step (s)", "warm step (s)", "network-only step (s)", "warm step CPU (s)",
                       "network-only CPU (s)"])
    print(f"renderer step (full backward) {full:.2f} s; network-only step {sum(net_only.values()):.2f} s; "
          f"published schedule (1 renderer step in {every}): {amortised:.2f} s per step on average, "
          f"{3600 / amortised:.0f} steps/hour")
    print(f"peak resident memory (warm steps): {peak:.0f} MB; data preparation (normals, candidates): {prep_s:.1f} s")
    payload = {"pairs": args.pairs, "precision": args.precision, "device": args.device, "points": [len(fi.points), len(fj.points)],
               "stages_first_s": first, "stages_warm_s": {k: v / n_warm for k, v in warm.items()},
               "total_first_s": total_first, "total_warm_s": total_warm, "peak_rss_mb": peak,
               "network_only_s": net_only, "network_only_total_s": sum(net_only.values()),
               "cpu_s": {"first": cpu_first, "warm": {k: v / n_warm for k, v in cpu_warm.items()}, "network_only": cpu_net},
               "renderer_every": every, "amortised_step_s": amortised, "steps_per_hour": 3600 / amortised,
               "target_s": 10.0, "prepare_s": prep_s}
    if device.type == "cuda":
        payload["peak_cuda_mb"] = torch.cuda.max_memory_allocated() / 2**20
    if args.crop_radius > 0:
        # the same batch, the same weights: whole-cloud gradients vs cropped ones
        import copy

        probe = L.Batch(pair, fi, fj, batch.rows)
        m0 = copy.deepcopy(model)
        g_full = step(m0, L.make_optimizers(m0, cfg), probe, cfg, device, {})
        crop_cfg = load_config(args.config, [f"point_pairs={args.pairs}", f"precision=\"{args.precision}\"",
                                      f"crop_radius={args.crop_radius}"])
        m1 = copy.deepcopy(model)
        crop_times: dict = {}
        g_crop = step(m1, L.make_optimizers(m1, crop_cfg), probe, crop_cfg, device, crop_times)
        crop_cpu = crop_times.pop("cpu")
        diff = {"viewpoints": compare(g_full, g_crop, True), "network": compare(g_full, g_crop, False)}
        payload["crop"] = {"radius": args.crop_radius, "stages_s": crop_times, "total_s": sum(crop_times.values()),
                           "cpu_s": crop_cpu,
                           "gradient_difference": diff}
        print(f"\ncrop {args.crop_radius} m: step {sum(crop_times.values()):.2f} s; gradient vs whole cloud: "
              f"viewpoints rel. L2 {diff['viewpoints']['relative_l2']:.3g} (cos {diff['viewpoints']['cosine']:.4f}), "
              f"network rel. L2 {diff['network']['relative_l2']:.3g} (cos {diff['network']['cosine']:.4f})")
    del grads
    write_json(args.out, payload)


if __name__ == "__main__":
    main()
