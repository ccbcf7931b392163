"""Would int8 keep the descriptors? Post-training quantisation of the network with NNCF.

int8 is wanted only where its fidelity holds. This converts the network to OpenVINO, quantises
it with NNCF (post-training), calibrated on view stacks drawn from SIMULATED training scans
(``--calib``: scene folders with ``cloud_bin_k.ply``, or folders of them; never the test scene),
and compares int8 with torch fp32: descriptor cosine (median, minimum) on real keypoints of the
shared redkitchen fragment (the fidelity bar) and on held-out validation rooms (``--val``, the
set the accuracy-controlled run tunes on), and network time against OpenVINO fp32, interleaved
in one run so that machine load hits both alike. The views are drawn as ``describe`` draws them
(:func:`mvdesc.inference.view_input`: the model's canonical sample, radius and keypoint frame).

Set-ups (``--setups``, comma-separated; default all): NNCF's presets, convolutions at either end kept
fp32, full bias correction, SmoothQuant on the convolutions, a larger calibration set, quantile
activation ranges, ``recipe`` (what precision int8 runs: :mod:`mvdesc.engines.int8`), and
``nncf.quantize_with_accuracy_control`` (quantisers put back to fp32, worst first, until the validation
rooms' median cosine is within ``--max-drop`` of fp32's, or their minimum within the bar's 0.05).
``--save-int8`` keeps the recipe's model, calibrated on these stacks, in the engines' disk cache.

``nncf`` is not a dependency of mvdesc (``pip install nncf`` to run this). Prints a table, writes JSON:

    python -m benchmarks.studies.int8_fidelity --checkpoint model/mvdesc/weights/default.safetensors \\
        --calib data/train/scene-0 data/train/scene-1 --val data/val/scene-0 [--setups recipe --save-int8]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import print_table, write_json
from mvdesc import engines
from mvdesc.checkpoint import load_model
from mvdesc.engines import int8 as int8_engine
from mvdesc.inference import frame_radius, view_input
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.pointcloud import PointCloud

BAR_MEDIAN, BAR_MIN = 0.99, 0.95
SETUPS = ("mixed", "performance", "mixed-first-fp32", "mixed-ends-fp32", "mixed-bias-correction", "mixed-smoothquant",
          "mixed-large-calib", "mixed-quantile", "recipe", "accuracy-control-median", "accuracy-control-min")


def view_stacks(net, pc: PointCloud, kp: np.ndarray) -> torch.Tensor:
    """(K, V, S, S) depth images of keypoints ``kp`` of ``pc``, drawn as ``describe`` draws them
    (the model's voxel sample, default radius and keypoint frame; the culled renderer)."""
    cfg = net.cfg
    vi = view_input(pc, kp, voxel_size=cfg.voxel_size, radius=cfg.default_radius, frame_radius=frame_radius(cfg))
    pts, rad, ctr, nrm = (torch.from_numpy(a) for a in (vi.points, vi.radii, vi.centres, vi.normals))
    ups = None if vi.ups is None else torch.from_numpy(vi.ups)
    with torch.no_grad():
        return net.render(pts, rad, ctr, nrm, ups=ups, index=net.renderer.cloud_index(pts, rad))


def scene_folders(paths: list[str]) -> list[Path]:
    """Each path a scene folder (it holds ``cloud_bin_0.ply``) or a folder of scene folders."""
    out = []
    for p in map(Path, paths):
        out += [p] if (p / "cloud_bin_0.ply").is_file() else sorted(q for q in p.iterdir() if (q / "cloud_bin_0.ply").is_file())
    if not out:
        sys.exit(f"error: no scene folder (with cloud_bin_0.ply) in {paths}")
    return out


def stack_set(net, scenes: list[Path], fragments: list[int], per_fragment: int, seed: int) -> torch.Tensor:
    """View stacks of ``per_fragment`` random points of each listed fragment of each scene."""
    rng = np.random.default_rng(seed)
    stacks = []
    for scene in scenes:
        for k in fragments:
            frag = scene / f"cloud_bin_{k}.ply"
            if frag.is_file():
                pc = read_cloud(frag)
                stacks.append(view_stacks(net, pc, rng.choice(len(pc), min(per_fragment, len(pc)), replace=False)))
    if not stacks:
        sys.exit(f"error: none of the fragments {fragments} under {[str(s) for s in scenes]}")
    return torch.cat(stacks)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)


def infer(compiled, x: np.ndarray, batch: int = 64) -> np.ndarray:
    request = compiled.create_infer_request()
    return np.concatenate([request.infer({0: x[i:i + batch]})[0].copy() for i in range(0, len(x), batch)])


def quantisers(nncf, model, calib: torch.Tensor, large: torch.Tensor, val: tuple | None, max_drop: float) -> dict:
    """name -> a function returning the quantised OpenVINO model of each set-up."""
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters as Adv
    from nncf.quantization.advanced_parameters import AdvancedSmoothQuantParameters
    from nncf.quantization.range_estimator import RangeEstimatorParametersSet

    def dataset(stacks: torch.Tensor):
        return nncf.Dataset([stacks[i:i + 16].numpy() for i in range(0, len(stacks), 16)])

    mixed = nncf.QuantizationPreset.MIXED

    def q(stacks=calib, **kw):  # subset_size counts the dataset's items (batches of 16): all of them
        return lambda: nncf.quantize(model, dataset(stacks), subset_size=-(-len(stacks) // 16), **{"preset": mixed, **kw})

    ops = [(op.get_friendly_name(), op.get_type_name()) for op in model.get_ordered_ops()]
    convs = [n for n, t in ops if t == "Convolution"]
    quantile = Adv(activations_range_estimator_params=RangeEstimatorParametersSet.MEAN_QUANTILE)

    def accuracy_control(statistic, drop: float, **kw):
        """Quantisers put back to fp32, worst first, until ``statistic`` of the validation rooms'
        cosines to torch fp32 is within ``drop`` of fp32's."""
        xv, refv = val

        def validate(compiled, items) -> float:
            return float(statistic(cosine(np.concatenate([compiled(x)[0] for x, _ in items]), np.concatenate([r for _, r in items]))))

        items = [(xv[i:i + 16], refv[i:i + 16]) for i in range(0, len(xv), 16)]
        return lambda: nncf.quantize_with_accuracy_control(
            model, dataset(calib), nncf.Dataset(items), validate, max_drop=drop, drop_type=nncf.DropType.ABSOLUTE,
            preset=mixed, subset_size=-(-len(calib) // 16), **kw)

    return {
        "mixed": q(),
        "performance": q(preset=nncf.QuantizationPreset.PERFORMANCE),
        "mixed-first-fp32": q(ignored_scope=nncf.IgnoredScope(names=convs[:1])),
        "mixed-ends-fp32": q(ignored_scope=nncf.IgnoredScope(names=convs[:1] + convs[-3:])),
        "mixed-bias-correction": q(fast_bias_correction=False),
        "mixed-smoothquant": q(model_type=nncf.ModelType.TRANSFORMER,
                               advanced_parameters=Adv(smooth_quant_alphas=AdvancedSmoothQuantParameters(convolution=0.15, matmul=-1))),
        "mixed-large-calib": q(stacks=large),
        "mixed-quantile": q(advanced_parameters=quantile),
        "recipe": lambda: int8_engine.quantise_model(model, calib.numpy()),  # what precision int8 runs
        "accuracy-control-median": accuracy_control(np.median, max_drop),
        "accuracy-control-min": accuracy_control(np.min, 1 - BAR_MIN, advanced_quantization_parameters=quantile),
    }


def fake_quantizers(qmodel) -> int:
    """The activation quantisers (FakeQuantize operations) left in a quantised model."""
    return sum(op.get_type_name() == "FakeQuantize" for op in qmodel.get_ordered_ops())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--calib", nargs="+", required=True, help="simulated TRAINING scenes (folders, or folders of them)")
    ap.add_argument("--val", nargs="*", default=[], help="held-out simulated VALIDATION scenes (accuracy control, and a second cosine)")
    ap.add_argument("--calib-scenes", type=int, default=4)
    ap.add_argument("--calib-per-fragment", type=int, default=32)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=256, help="test keypoints of cloud_bin_0")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-drop", type=float, default=0.005, help="accuracy-control-median: allowed drop of the validation median cosine")
    ap.add_argument("--setups", default=",".join(SETUPS))
    ap.add_argument("--save-int8", action="store_true",
                    help="also keep the recipe's int8 model (these calibration stacks) in the engines' cache: what precision int8 reads")
    ap.add_argument("--out", default="benchmarks/results/int8_fidelity.json")
    args = ap.parse_args()
    try:
        import nncf
        import openvino as ov
    except ImportError as e:
        sys.exit(f"error: this benchmark needs openvino and nncf ({e}); pip install nncf")
    names = [s for s in args.setups.split(",") if s]
    if unknown := set(names) - set(SETUPS):
        sys.exit(f"error: unknown set-ups {sorted(unknown)}; choose from {SETUPS}")
    torch.set_num_threads(args.threads)

    net = load_model(args.checkpoint).model
    scenes = scene_folders(args.calib)[: args.calib_scenes]
    calib = stack_set(net, scenes, [0, 5], args.calib_per_fragment, seed=0)
    large = stack_set(net, scenes, list(range(12)), 2 * args.calib_per_fragment, seed=1) if "mixed-large-calib" in names else calib
    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    pc = read_cloud(folder / "cloud_bin_0.ply")
    kp = unique_keypoints(read_keypoints(folder / "cloud_bin_0.keypoints.txt"))[: args.keypoints]
    test = view_stacks(net, pc, kp)
    reference = engines.network_engine(net, "torch", "fp32")
    ref = reference(test).numpy()
    val = None
    if args.val:
        xv = stack_set(net, scene_folders(args.val), [0, 5], 64, seed=2)
        val = (xv.numpy(), reference(xv).numpy())
    elif any(n.startswith("accuracy-control") for n in names):
        sys.exit("error: the accuracy-control set-up needs --val (held-out validation scenes)")

    model = engines.openvino_model(net, test.shape[-1], test.shape[1])
    core = ov.Core()
    config = {"INFERENCE_PRECISION_HINT": "f32", "PERFORMANCE_HINT": "LATENCY", "INFERENCE_NUM_THREADS": args.threads}
    fp32 = core.compile_model(model, "CPU", config)
    x, batch = test.numpy(), test.numpy()[:64]

    def fidelity(compiled) -> dict:
        c = cosine(infer(compiled, x), ref)
        row = {"cos_median": round(float(np.median(c)), 4), "cos_min": round(float(c.min()), 4)}
        if val is not None:
            cv = cosine(infer(compiled, val[0]), val[1])
            row.update(val_median=round(float(np.median(cv)), 4), val_min=round(float(cv.min()), 4))
        row["meets_bar"] = bool(row["cos_median"] >= BAR_MEDIAN and row["cos_min"] >= BAR_MIN)
        return row

    rows = [{"setup": "OpenVINO fp32 (reference engine)", **fidelity(fp32)}]
    build = quantisers(nncf, model, calib, large, val, args.max_drop)
    for name in names:
        t0 = time.perf_counter()
        qmodel = build[name]()
        quantise_s = time.perf_counter() - t0
        quantised = core.compile_model(qmodel, "CPU", config)
        row = {"setup": f"int8, {name}", **fidelity(quantised)}
        rf, rq = fp32.create_infer_request(), quantised.create_infer_request()
        rf.infer({0: batch})
        rq.infer({0: batch})
        tf, tq = [], []
        for _ in range(args.repeats):  # interleaved: the same load on both
            t = time.perf_counter()
            rf.infer({0: batch})
            tf.append(time.perf_counter() - t)
            t = time.perf_counter()
            rq.infer({0: batch})
            tq.append(time.perf_counter() - t)
        row.update(ms_per_kp=round(1000 * min(tq) / len(batch), 2), fp32_ms_per_kp=round(1000 * min(tf) / len(batch), 2),
                   vs_fp32=f"{min(tf) / min(tq):.2f}x", quantizers=fake_quantizers(qmodel), quantise_s=round(quantise_s, 1))
        rows.append(row)
        print(row, flush=True)
    if args.save_int8:
        int8_engine.quantise(net, calib.numpy(), source=" ".join(str(s) for s in scenes))
        print(f"kept the int8 model ({int8_engine.KIND}) in {engines.cache_dir()}")
    cols = ["setup", "cos_median", "cos_min"] + (["val_median", "val_min"] if val is not None else [])
    print_table(rows, cols + ["meets_bar", "ms_per_kp", "fp32_ms_per_kp", "vs_fp32", "quantizers"])
    print(f"fidelity bar: median >= {BAR_MEDIAN}, min >= {BAR_MIN}, against torch fp32 (cloud_bin_0 keypoints)")
    write_json(args.out, {"checkpoint": args.checkpoint, "calibration_scenes": [str(s) for s in scenes],
                          "calibration_stacks": int(len(calib)), "large_calibration_stacks": int(len(large)),
                          "validation_scenes": args.val, "validation_stacks": 0 if val is None else int(len(val[0])),
                          "test_keypoints": int(len(kp)), "threads": args.threads, "rows": rows})


if __name__ == "__main__":
    main()
