"""Would int8 keep the descriptors? Post-training quantisation of the network with NNCF.

int8 is wanted only where its fidelity holds. This converts the network to OpenVINO, quantises
it with NNCF (post-training, per-tensor activations), calibrated on view stacks rendered from
SIMULATED training scans (``--calib``: a folder of scene folders with ``cloud_bin_k.ply``; never
the test scene), and compares int8 with torch fp32 on real keypoints of the shared redkitchen
fragment: descriptor cosine (median, minimum) and network time against OpenVINO fp32, interleaved
in one run so that machine load hits both alike. Several quantisation set-ups are tried, including
keeping the first / last convolutions in fp32.

``nncf`` is not a dependency of mvdesc (``pip install nncf`` to run this). Prints a table, writes JSON:

    python -m benchmarks.studies.int8_fidelity --checkpoint ../shared/weights/mvdesc-3dmatch --calib data/train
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
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.ops.normals import keypoint_normals
from mvdesc.pointcloud import PointCloud


def view_stacks(net, pc: PointCloud, kp: np.ndarray) -> torch.Tensor:
    """(K, V, S, S) depth images of keypoints ``kp`` of ``pc``: the model's own renderer, culled,
    at the model's default point radius."""
    r = net.renderer
    pts = torch.from_numpy(pc.points)
    radii = torch.full((len(pts),), net.cfg.default_radius)
    with torch.no_grad():
        return r(pts, radii, pts[torch.from_numpy(kp)], torch.from_numpy(keypoint_normals(pc, kp)),
                 index=r.cloud_index(pts, radii))


def calibration_set(net, root: Path, scenes: int, per_fragment: int, seed: int) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    stacks = []
    for scene in sorted(p for p in root.iterdir() if p.is_dir())[:scenes]:
        for k in (0, 5):
            frag = scene / f"cloud_bin_{k}.ply"
            if frag.is_file():
                pc = read_cloud(frag)
                stacks.append(view_stacks(net, pc, rng.choice(len(pc), per_fragment, replace=False)))
    if not stacks:
        sys.exit(f"error: no cloud_bin_0.ply / cloud_bin_5.ply under the scene folders of {root}")
    return torch.cat(stacks)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--calib", required=True, help="folder of simulated scenes (cloud_bin_0/5.ply each)")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--keypoints", type=int, default=256, help="test keypoints of cloud_bin_0")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--out", default="benchmarks/results/int8_fidelity.json")
    args = ap.parse_args()
    try:
        import nncf
        import openvino as ov
    except ImportError as e:
        sys.exit(f"error: this benchmark needs openvino and nncf ({e}); pip install nncf")

    net = load_model(args.checkpoint).model
    calib = calibration_set(net, Path(args.calib), scenes=4, per_fragment=32, seed=0)
    folder = Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen"
    pc = read_cloud(folder / "cloud_bin_0.ply")
    kp = unique_keypoints(read_keypoints(folder / "cloud_bin_0.keypoints.txt"))[: args.keypoints]
    test = view_stacks(net, pc, kp)
    ref = engines.network_engine(net, "torch", "fp32")(test).numpy()

    model = engines._openvino_model(net, test.shape[-1], test.shape[1])
    core = ov.Core()
    config = {"INFERENCE_PRECISION_HINT": "f32", "PERFORMANCE_HINT": "LATENCY"}
    fp32 = core.compile_model(model, "CPU", config)
    convs = [op.get_friendly_name() for op in model.get_ordered_ops() if op.get_type_name() == "Convolution"]
    dataset = nncf.Dataset([calib[i:i + 16].numpy() for i in range(0, len(calib), 16)])
    setups = {
        "mixed preset": dict(preset=nncf.QuantizationPreset.MIXED),
        "performance preset": dict(preset=nncf.QuantizationPreset.PERFORMANCE),
        "mixed, first conv fp32": dict(preset=nncf.QuantizationPreset.MIXED, ignored_scope=nncf.IgnoredScope(names=convs[:1])),
        "mixed, first + last 3 convs fp32": dict(preset=nncf.QuantizationPreset.MIXED,
                                                  ignored_scope=nncf.IgnoredScope(names=convs[:1] + convs[-3:])),
    }
    x, batch = test.numpy(), test.numpy()[:64]
    rows = []
    out_fp32 = fp32.create_infer_request().infer({0: x})[0]
    c = cosine(out_fp32, ref)
    rows.append({"setup": "OpenVINO fp32 (reference engine)", "cos_median": round(float(np.median(c)), 4),
                 "cos_min": round(float(c.min()), 4), "ms_per_kp": "", "vs_fp32": ""})
    for name, kwargs in setups.items():
        t0 = time.perf_counter()
        quantised = core.compile_model(nncf.quantize(model, dataset, subset_size=len(calib), **kwargs), "CPU", config)
        quantise_s = time.perf_counter() - t0
        c = cosine(quantised.create_infer_request().infer({0: x})[0], ref)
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
        rows.append({"setup": f"int8, {name}", "cos_median": round(float(np.median(c)), 4), "cos_min": round(float(c.min()), 4),
                     "ms_per_kp": round(1000 * min(tq) / len(batch), 1), "fp32_ms_per_kp": round(1000 * min(tf) / len(batch), 1),
                     "vs_fp32": f"{min(tf) / min(tq):.2f}x", "quantise_s": round(quantise_s, 1)})
    print_table(rows, ["setup", "cos_median", "cos_min", "ms_per_kp", "fp32_ms_per_kp", "vs_fp32"])
    print("fidelity bar (issue 9): median >= 0.99, min >= 0.95, against torch fp32")
    write_json(args.out, {"calibration_stacks": int(len(calib)), "test_keypoints": int(len(kp)),
                          "rows": rows})


if __name__ == "__main__":
    main()
