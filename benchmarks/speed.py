"""Speed harness: where a describe request spends its time, and how that grows.

On the shared 258k-point fragment cloud_bin_0 with the published weights, in one run:

* fixed cost per request: reading the PLY, normals (of the whole cloud vs at the
  keypoints alone), radii, the culling index;
* rendering per keypoint: whole cloud vs culled (and that the images are identical);
* the network per keypoint on every engine: torch eager fp32/bf16, torch.compile, ONNX Runtime
  fp32, OpenVINO fp32/bf16, each with its fidelity to torch fp32 (cosine), at 1 and 2 threads;
* describe() totals, default vs exact, as keypoints grow (50 -> 5000) and as the cloud grows
  (random subsets), Open3D FPFH on the same keypoints as a ratio;
* optionally (``--cli``) the whole ``mvdesc describe`` process at 50 and 550 keypoints, default
  and ``--exact``: the marginal cost per keypoint;
* ``--parts register``: ``mvdesc register`` of the shared pair against Open3D's tutorial pipeline,
  both whole processes, paired and interleaved (:mod:`benchmarks.speed_register`);
* peak resident memory after each part.

Prints tables, writes JSON and a PNG plot. ``--quick``: small counts, one repeat, no torch.compile.

usage: python -m benchmarks.speed --checkpoint ../shared/weights/mvdesc-3dmatch [--quick] [--cli]
"""

from __future__ import annotations

import argparse
import copy
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import machine, print_table, write_json
from benchmarks.speed_register import register_rows
from mvdesc import engines
from mvdesc.baselines import fpfh
from mvdesc.checkpoint import load_model
from mvdesc.engines.openvino_engine import embedder
from mvdesc.inference import DescribeStats, describe
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.ops.normals import estimate_normals, keypoint_normals, with_normals
from mvdesc.ops.radii import point_radii
from mvdesc.pointcloud import PointCloud
from mvdesc.render.culling import build_index, render_culled
from mvdesc.render.rasterize import render_numba


def peak_mb() -> float:
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def cosines(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    c = (np.asarray(a) * np.asarray(b)).sum(1)
    return round(float(c.min()), 5), round(float(np.median(c)), 5)


def fixed_cost(path: Path, kp: np.ndarray, radius: float, repeats: int) -> list[dict]:
    """Per-request work before any rendering: before (Open3D read + whole-cloud normals) and
    now (one-read PLY + normals at the keypoints + culling index)."""
    import open3d as o3d

    def before():
        pcd = o3d.io.read_point_cloud(str(path))
        pts = np.asarray(pcd.points).astype(np.float32)
        nrm = estimate_normals(pts)
        return pts, nrm

    def now():
        pc = read_cloud(path)
        keypoint_normals(pc, kp)
        build_index(pc.points, point_radii(pc.points, radius) * 0.5)

    rows = []
    for name, fn in (("before: Open3D read + normals of every point", before), ("now: fast read + keypoint normals + index", now)):
        rows.append({"part": "fixed", "what": name, "ms": round(1000 * best_of(fn, repeats), 1), "peak_mb": peak_mb()})
    pc = read_cloud(path)
    for name, fn in (("read PLY", lambda: read_cloud(path)), (f"normals at {len(kp)} keypoints", lambda: keypoint_normals(pc, kp)),
                     ("normals of every point", lambda: with_normals(pc)),
                     ("culling index", lambda: build_index(pc.points, point_radii(pc.points, radius) * 0.5))):
        rows.append({"part": "fixed", "what": name, "ms": round(1000 * best_of(fn, repeats), 1), "peak_mb": peak_mb()})
    return rows


def render_rows(net, pc: PointCloud, kp: np.ndarray, repeats: int) -> tuple[list[dict], torch.Tensor]:
    r = net.renderer
    pts = torch.from_numpy(pc.points)
    radii = torch.full((len(pts),), net.cfg.default_radius * r.cfg.radius_ratio)
    nrm = torch.from_numpy(keypoint_normals(pc, kp))
    with torch.no_grad():
        mvp = r.camera_matrices(pts[torch.from_numpy(kp)], nrm).reshape(-1, 4, 4)
    args = (64, r.cfg.znear, r.cfg.zfar, r.tan_half_fov)
    index = build_index(pts, radii)
    render_culled(index, mvp[:2], *args)
    render_numba(pts, radii, mvp[:2], *args)  # compile / warm up
    out = {}
    st = {}
    t_full = best_of(lambda: out.__setitem__("full", render_numba(pts, radii, mvp, *args)), repeats)
    t_cull = best_of(lambda: out.__setitem__("culled", render_culled(index, mvp, *args, stats=st)), repeats)
    same = bool(torch.equal(out["full"], out["culled"]))
    k = len(kp)
    share = float(st["cells_in_frustum"].mean() / st["cells"])
    rows = [
        {"part": "render", "what": f"whole cloud ({len(pts)} points)", "ms_per_kp": round(1000 * t_full / k, 2), "peak_mb": peak_mb()},
        {"part": "render", "what": f"culled ({share:.0%} of cells in a frustum, {st['cells_drawn'].mean() / st['cells']:.0%} drawn; "
                                   f"identical: {same})", "ms_per_kp": round(1000 * t_cull / k, 2), "peak_mb": peak_mb()},
    ]
    return rows, out["culled"].view(k, -1, 64, 64)


def network_rows(net, images: torch.Tensor, repeats: int, threads: list[int], quick: bool) -> list[dict]:
    k = images.shape[0]
    ref = engines.network_engine(net, "torch", "fp32")(images).numpy()
    candidates = [("torch eager", "fp32"), ("torch eager", "bf16")]
    if not quick:
        candidates.append(("torch.compile", "fp32"))
    candidates += [("onnxruntime", "fp32"), ("openvino", "fp32"), ("openvino", "bf16")]
    rows = []
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        for name, prec in candidates:
            try:
                fn = _engine_fn(net, name, prec, images, n_threads)
            except Exception as exc:  # an engine that is not installed or cannot export: say so
                rows.append({"part": "network", "what": f"{name} {prec}", "threads": n_threads, "error": f"{type(exc).__name__}: {exc}"[:80]})
                continue
            desc = fn()
            secs = best_of(fn, repeats)
            cmin, cmed = cosines(desc, ref)
            rows.append({"part": "network", "what": f"{name} {prec}", "threads": n_threads, "ms_per_kp": round(1000 * secs / k, 2),
                         "cos_min": cmin, "cos_median": cmed, "peak_mb": peak_mb()})
    torch.set_num_threads(max(threads))
    return rows


def _engine_fn(net, name: str, prec: str, images: torch.Tensor, n_threads: int):
    if name == "torch eager":
        eng = engines.network_engine(net, "torch", prec)
        return lambda: eng(images).numpy()
    if name == "torch.compile":
        emb = torch.compile(embedder(copy.deepcopy(net)).eval())
        with torch.inference_mode():
            emb(images)

        def run():
            with torch.inference_mode():
                return emb(images).numpy()
        return run
    if name == "onnxruntime":
        import onnxruntime as ort

        path = Path(tempfile.mkdtemp()) / "net.onnx"
        torch.onnx.export(embedder(copy.deepcopy(net)).eval(), (images[:2],), str(path), input_names=["images"],
                          output_names=["desc"], dynamic_axes={"images": {0: "b"}, "desc": {0: "b"}}, dynamo=False)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = n_threads
        sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        x = images.numpy()
        return lambda: sess.run(None, {"images": x})[0]
    if name == "openvino":
        import openvino as ov

        model = engines._openvino_model(net, images.shape[-1], images.shape[1])
        hint = "bf16" if prec == "bf16" else "f32"
        compiled = ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": hint, "PERFORMANCE_HINT": "LATENCY",
                                                           "INFERENCE_NUM_THREADS": n_threads})
        req = compiled.create_infer_request()
        x = images.numpy()
        return lambda: req.infer({0: x})[0].copy()
    raise ValueError(name)


def describe_rows(model, pc: PointCloud, kp_all: np.ndarray, counts: list[int], sizes: list[float], repeats: int) -> list[dict]:
    rows = []
    raw = PointCloud(pc.points)  # no normals: describe estimates them, as for a file without any
    describe(raw, kp_all[:8], model)  # warm up: export + compile the engine once
    for count in counts:
        kp = kp_all[:count]
        for label, kw in (("default", {}), ("exact", {"exact": True})):
            if label == "exact" and count > 500:
                continue  # the reference path is slow; its growth is clear from the smaller counts
            st = DescribeStats()
            t = time.perf_counter()
            describe(raw, kp, model, stats=st, progress=False, **kw)
            secs = time.perf_counter() - t
            rows.append({"part": "describe", "what": label, "points": len(pc), "keypoints": count,
                         "ms_per_kp": round(1000 * secs / count, 2), "prepare_ms": round(1000 * st.prepare_s, 1),
                         "index_ms": round(1000 * st.index_s, 1), "render_ms": round(1000 * st.render_s, 1),
                         "network_ms": round(1000 * st.network_s, 1), "total_ms": round(1000 * secs, 1), "peak_mb": peak_mb()})
        t = time.perf_counter()
        fpfh(with_normals(raw), kp)
        f_secs = time.perf_counter() - t
        rows.append({"part": "describe", "what": "Open3D FPFH", "points": len(pc), "keypoints": count,
                     "ms_per_kp": round(1000 * f_secs / count, 2), "total_ms": round(1000 * f_secs, 1), "peak_mb": peak_mb()})
    rng = np.random.default_rng(0)
    n_kp = min(counts[0], 100)
    for share in sizes:
        keep = np.sort(np.r_[np.arange(n_kp), rng.choice(np.arange(n_kp, len(pc)), int(share * len(pc)) - n_kp, replace=False)])
        sub = PointCloud(pc.points[keep])
        t = time.perf_counter()
        describe(sub, np.arange(n_kp), model, progress=False)
        secs = time.perf_counter() - t
        rows.append({"part": "cloud size", "what": "default", "points": len(sub), "keypoints": n_kp,
                     "ms_per_kp": round(1000 * secs / n_kp, 2), "total_ms": round(1000 * secs, 1), "peak_mb": peak_mb()})
    return rows


def cli_rows(checkpoint: str, cloud: Path, kp_all: np.ndarray, repeats: int) -> list[dict]:
    """Whole ``mvdesc describe`` processes at 50 and 550 keypoints: marginal ms per keypoint."""
    exe = str(Path(sys.executable).with_name("mvdesc"))
    tmp = Path(tempfile.mkdtemp())
    rows = []
    for label, extra in (("default", []), ("--exact", ["--exact"])):
        secs = {}
        for count in (50, 550):
            kp_file = tmp / f"kp{count}.txt"
            kp_file.write_text("\n".join(str(i) for i in kp_all[:count]) + "\n")
            ck = ["--checkpoint", checkpoint] if checkpoint else []  # none given: the bundled default
            cmd = [exe, "describe", str(cloud), "--keypoints", str(kp_file), *ck, "--out", str(tmp / "d.npy"), *extra]
            best = float("inf")
            for _ in range(repeats):
                t = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True)
                best = min(best, time.perf_counter() - t)
            secs[count] = best
        marginal = 1000 * (secs[550] - secs[50]) / 500
        rows.append({"part": "cli", "what": f"mvdesc describe {label}", "s_50": round(secs[50], 2), "s_550": round(secs[550], 2),
                     "marginal_ms_per_kp": round(marginal, 2), "fixed_s": round(secs[50] - 50 * marginal / 1000, 2)})
    return rows


# argv: checkpoint, cloud, keypoint, and "torch" (load_model, the torch model) or "file" (a
# ModelFile read without torch, which must then stay unimported)
STARTUP = r"""
import json, sys, time
torch_free = sys.argv[4] == "file"
t0 = time.perf_counter()
import mvdesc.cli  # noqa: F401  what `mvdesc --help` pays
t1 = time.perf_counter()
import numpy as np
from mvdesc.inference import DescribeStats, describe
if torch_free:
    from mvdesc.engines import model_file_engine as engine
    from mvdesc.model_file import read_model_file as load
else:
    from mvdesc.checkpoint import load_model as load
    from mvdesc.engines import network_engine
    engine = lambda lm: network_engine(lm.model)
t2 = time.perf_counter()
model = load(sys.argv[1] or None)
t3 = time.perf_counter()
engine(model)  # the OpenVINO export: read from MVDESC_CACHE_DIR (torch: or traced, converted and written)
t4 = time.perf_counter()
from mvdesc.io import read_cloud
pc = read_cloud(sys.argv[2])
t5 = time.perf_counter()
st = DescribeStats()
describe(pc, [int(sys.argv[3])], model, progress=False, stats=st)
t6 = time.perf_counter()
if torch_free:
    assert st.extra["torch_free"] and "torch" not in sys.modules, "the warm path imported torch"
print(json.dumps({"import cli": t1 - t0, ("import library (no torch)" if torch_free else "import torch + library"): t2 - t1,
                  ("read checkpoint" if torch_free else "load checkpoint"): t3 - t2, "network engine": t4 - t3,
                  "read cloud": t5 - t4, "describe 1 keypoint": t6 - t5, "renderer": st.extra["renderer"]}))
"""


def startup_rows(checkpoint: str, cloud: Path, keypoint: int, repeats: int) -> list[dict]:
    """The fixed cost of a fresh process by stage, with an empty export cache (the first run on a
    machine) and with the cache the first run left (every later run); and the whole one-keypoint
    ``mvdesc describe`` process (against the 2 s target)."""
    import json
    import os

    cache = Path(tempfile.mkdtemp(prefix="mvdesc-speed-cache-"))
    env = {**os.environ, "MVDESC_CACHE_DIR": str(cache)}
    rows = []
    for label, mode in (("cold export cache", "torch"), ("warm export cache", "torch"),
                        ("warm caches, torch-free (a ModelFile)", "file")):
        out = subprocess.run([sys.executable, "-c", STARTUP, checkpoint or "", str(cloud), str(keypoint), mode],
                             env=env, check=True, capture_output=True, text=True)
        stages = json.loads(out.stdout.strip().splitlines()[-1])
        times = {k: round(v, 2) for k, v in stages.items() if isinstance(v, float)}
        rows.append({"part": "startup", "what": label, **times, "total_s": round(sum(times.values()), 2),
                     **{k: v for k, v in stages.items() if not isinstance(v, float)}})
    exe = str(Path(sys.executable).with_name("mvdesc"))
    kp_file = cache / "kp1.txt"
    kp_file.write_text(f"{keypoint}\n")
    ck = ["--checkpoint", checkpoint] if checkpoint else []
    for label, cmd in (("mvdesc --help", [exe, "--help"]),
                       ("mvdesc describe, 1 keypoint", [exe, "describe", str(cloud), "--keypoints", str(kp_file), *ck,
                                                        "--out", str(cache / "d.npy")])):
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, env=env)
            best = min(best, time.perf_counter() - t)
        rows.append({"part": "startup", "what": label + " (process)", "total_s": round(best, 2)})
    return rows


MEMORY = r"""
import json, resource, sys, time
import numpy as np
from mvdesc.checkpoint import load_model
from mvdesc.inference import describe
n = int(sys.argv[2])
g = np.random.default_rng(0)

u = g.uniform(0, 1, (n, 2)).astype(np.float32) * [8.0, 3.0]
walls = g.integers(0, 5, n)  # a room: floor, ceiling and three walls, 5 million points
pts = np.empty((n, 3), np.float32)
pts[walls == 0] = np.c_[u[walls == 0, 0], u[walls == 0, 1] * 2, np.zeros((walls == 0).sum())]
pts[walls == 1] = np.c_[u[walls == 1, 0], u[walls == 1, 1] * 2, np.full((walls == 1).sum(), 2.6)]
pts[walls == 2] = np.c_[u[walls == 2, 0], np.zeros((walls == 2).sum()), u[walls == 2, 1] * 0.87]
pts[walls == 3] = np.c_[np.zeros((walls == 3).sum()), u[walls == 3, 0] * 0.75, u[walls == 3, 1] * 0.87]
pts[walls == 4] = np.c_[u[walls == 4, 0], np.full((walls == 4).sum(), 6.0), u[walls == 4, 1] * 0.87]
pts += g.normal(0, 0.002, pts.shape).astype(np.float32)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
lm = load_model(sys.argv[1] or None)
t = time.perf_counter()
d = describe(pts, g.choice(n, 100, replace=False), lm, progress=False)
print(json.dumps({"points": n, "cloud_mb": pts.nbytes / 2**20, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "peak_before_model_mb": before, "describe_100_s": time.perf_counter() - t}))
"""


def memory_rows(checkpoint: str, points: int) -> list[dict]:
    """Peak resident memory of a process describing 100 keypoints of a generated
    ``points``-point cloud (the bar: 5 million points within 4 GB)."""
    import json

    out = subprocess.run([sys.executable, "-c", MEMORY, checkpoint or "", str(points)], check=True, capture_output=True,
                         text=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    return [{"part": "memory", "what": f"describe 100 keypoints of {points:,} points",
             **{k: round(v, 1) for k, v in res.items()}}]


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    d = [r for r in rows if r["part"] == "describe"]
    for what in ("default", "exact", "Open3D FPFH"):
        pts = [(r["keypoints"], r["ms_per_kp"]) for r in d if r["what"] == what]
        if pts:
            axes[0].plot(*zip(*pts), marker="o", label=what)
    axes[0].set(xscale="log", yscale="log", xlabel="keypoints", ylabel="ms per keypoint (whole describe)", title="cost vs keypoints")
    axes[0].legend()
    s = [(r["points"], r["ms_per_kp"]) for r in rows if r["part"] == "cloud size"]
    if s:
        axes[1].plot(*zip(*s), marker="o")
    axes[1].set(xlabel="cloud points", ylabel="ms per keypoint", title="cost vs cloud size (default)")
    net = [r for r in rows if r["part"] == "network" and "ms_per_kp" in r]
    labels = [f"{r['what']}\n{r['threads']}t" for r in net]
    axes[2].barh(range(len(net)), [r["ms_per_kp"] for r in net])
    axes[2].set_yticks(range(len(net)), labels, fontsize=7)
    axes[2].set(xlabel="ms per keypoint", title="network engines")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def batch_rows(net, repeats: int) -> list[dict]:
    """The network engine describe() uses, per keypoint, at batch sizes 1 to 128: whether
    gathering concurrent requests into one network call would pay (timing only, so the view
    stacks are random images of the model's own shape)."""
    eng = engines.network_engine(net, "auto", "auto")
    cfg = net.cfg.render
    x = torch.rand(128, cfg.num_views, cfg.image_size, cfg.image_size, generator=torch.Generator().manual_seed(0))
    rows = []
    for bs in (1, 4, 16, 32, 64, 128):
        eng(x[:bs])
        n = max(2, 256 // bs)
        secs = best_of(lambda b=bs, n=n: [eng(x[:b]) for _ in range(n)], repeats)
        rows.append({"part": "batch", "what": f"{eng.name} {eng.precision}, batch {bs}", "ms_per_kp": round(1000 * secs / (n * bs), 2)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", default="", help="default: the bundled default checkpoint")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--quick", action="store_true", help="small counts, one repeat, no torch.compile")
    ap.add_argument("--cli", action="store_true", help="also time whole mvdesc describe processes (50 and 550 keypoints)")
    ap.add_argument("--parts", default="startup,register,memory,fixed,render,network,describe",
                    help="comma-separated parts to run: startup, register, memory, fixed, render, network, describe, "
                         "batch (and cli with --cli)")
    ap.add_argument("--register-keypoints", type=int, default=1000)
    ap.add_argument("--register-pairs", type=int, default=3, help="counted (mvdesc, Open3D) pairs of whole processes, after one warm-up pair")
    ap.add_argument("--memory-points", type=int, default=5_000_000)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="benchmarks/results/speed.json")
    args = ap.parse_args()
    repeats = args.repeats or (1 if args.quick else 2)
    counts = [50, 200] if args.quick else [50, 200, 500, 1000, 2000, 5000]
    sizes = [0.25, 1.0] if args.quick else [0.125, 0.25, 0.5, 1.0]
    threads = [torch.get_num_threads()] if args.quick else sorted({1, torch.get_num_threads()})

    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    path = folder / "cloud_bin_0.ply"
    kp_file = unique_keypoints(read_keypoints(folder / "cloud_bin_0.keypoints.txt"))  # the file lists a few twice
    rng = np.random.default_rng(0)
    pc = read_cloud(path)
    kp_all = np.r_[kp_file, rng.choice(np.setdiff1d(np.arange(len(pc)), kp_file), max(0, max(counts) - len(kp_file)), replace=False)]
    model = load_model(args.checkpoint or None)
    net = model.model
    t_start = time.perf_counter()
    parts = set(args.parts.split(","))
    rows = []
    if "startup" in parts:
        rows += startup_rows(args.checkpoint, path, int(kp_all[0]), repeats)
    if "register" in parts:
        rows += register_rows(args.checkpoint, folder, args.register_keypoints, args.register_pairs)
    if "memory" in parts:
        rows += memory_rows(args.checkpoint, args.memory_points)
    rows += fixed_cost(path, kp_all[:500], net.cfg.default_radius, repeats) if "fixed" in parts else []
    if parts & {"render", "network"}:
        r_rows, images = render_rows(net, pc, kp_all[:16 if args.quick else 32], repeats)
        rows += r_rows if "render" in parts else []
        if "network" in parts:
            rows += network_rows(net, images, repeats, threads, args.quick)
    if "batch" in parts:
        rows += batch_rows(net, repeats)
    if "describe" in parts:
        rows += describe_rows(model, pc, kp_all, counts, sizes, repeats)
    if args.cli:
        rows += cli_rows(args.checkpoint, path, kp_all, repeats)
    for part in ("startup", "register", "memory", "fixed", "render", "network", "batch", "describe", "cloud size", "cli"):
        sub = [r for r in rows if r["part"] == part]
        if sub:
            cols = list(dict.fromkeys(c for r in sub for c in r))
            print(f"\n## {part}")
            print_table(sub, cols)
    import os

    load = os.getloadavg()
    here = machine()
    feats = [k for k, v in here["cpu_features"].items() if v and k != "native_bf16"]
    print(f"\n{torch.get_num_threads()} torch threads, {os.cpu_count()} CPUs ({here['cpu']}; {', '.join(feats) or 'no AVX-512'}), "
          f"load average {load[0]:.1f}; harness took {time.perf_counter() - t_start:.0f} s")
    write_json(args.out, {"benchmark": "speed", "args": vars(args), "model": model.model_id, "load_average": load, "rows": rows})
    if parts >= {"network", "describe"}:
        plot(rows, Path(args.out).with_suffix(".png"))


if __name__ == "__main__":
    main()
