"""int8 and fp32 on each instruction set the CPU plugin may use: which kernels OpenVINO runs, how
fast the network is, and how far the descriptors move.

precision ``auto`` picks int8 wherever OpenVINO's int8 kernels beat its fp32 ones
(:func:`mvdesc.engines.cpu.cpu_features` ``fast_int8``). On a CPU without VNNI, oneDNN's AVX2 int8
kernels form each dot product in two instructions (and could saturate their 16-bit pair sums); this
measures both on one machine by holding oneDNN's kernels to an instruction set
(``ONEDNN_MAX_CPU_ISA``, e.g. ``AVX2``: what a CPU with AVX2 alone is given), each set-up in a
fresh process, interleaved over ``--repeats``: the network's seconds for ``--keypoints`` keypoints of
each fragment (``describe``'s own stage timer, after a warm-up), the kernels the compiled model
runs (its runtime graph's primitive types), and each set-up's descriptors against the first
one's (cosine median and minimum, same keypoints).

    python -m benchmarks.studies.int8_isa --fragments /work/redkitchen-fused/7-scenes-redkitchen \\
        --names 0,5,12 --isas native,AVX2 --precisions fp32,int8
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

_CHILD = r"""
import collections, json, sys, time
import numpy as np
import mvdesc.engines.openvino_engine as oe
from mvdesc.inference import describe
from mvdesc.inference.describing import DescribeStats
from mvdesc.io import read_cloud
from mvdesc.model_file import read_model_file

engines = []
init = oe.OpenVINOEngine.__init__
def keep(self, *a, **k):
    init(self, *a, **k)
    engines.append(self)
oe.OpenVINOEngine.__init__ = keep

checkpoint, precision, keypoints, out, *clouds = sys.argv[1:]
model = read_model_file(checkpoint)
network_s, descs = 0.0, {}
for k, path in enumerate(clouds):
    cloud = read_cloud(path)
    kp = np.random.default_rng(k).choice(len(cloud.points), int(keypoints), replace=False)
    if k == 0:
        describe(cloud, kp[:64], model, precision=precision, progress=False)  # builds the engine
    st = DescribeStats()
    descs[str(k)] = describe(cloud, kp, model, precision=precision, progress=False, stats=st)
    network_s += st.network_s
np.savez(out, **descs)
kernels = collections.Counter()
for op in engines[-1].compiled.get_runtime_model().get_ops():
    info = op.get_rt_info()
    if "primitiveType" in info and "layerType" in info:
        kind = info["layerType"].astype(str)
        if kind in ("Convolution", "Deconvolution", "MVN"):
            kernels[kind + ": " + info["primitiveType"].astype(str)] += 1
print(json.dumps({"precision": st.extra["precision"], "network_s": network_s, "kernels": dict(kernels)}))
"""


def _cpu() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return "unknown CPU"
    name = next((ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")), "unknown CPU")
    flags = next((ln.split(":", 1)[1].split() for ln in text.splitlines() if ln.startswith("flags")), [])
    isa = [f for f in ("avx2", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_int8") if f in flags]
    return f"{name} ({', '.join(isa)}), {os.cpu_count()} CPUs"


def _run(checkpoint: str, precision: str, isa: str, keypoints: int, clouds: list[str], out: Path) -> dict:
    env = dict(os.environ)
    env.pop("ONEDNN_MAX_CPU_ISA", None)
    if isa != "native":
        env["ONEDNN_MAX_CPU_ISA"] = isa
    res = subprocess.run([sys.executable, "-c", _CHILD, checkpoint, precision, str(keypoints), str(out), *clouds],
                         capture_output=True, text=True, env=env, timeout=1800)
    if res.returncode != 0:
        raise SystemExit(f"{precision} / {isa} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default=None, help="default: the bundled default checkpoint")
    ap.add_argument("--fragments", required=True, help="folder of cloud_bin_K.ply")
    ap.add_argument("--names", default="0,5,12", help="fragment numbers K")
    ap.add_argument("--keypoints", type=int, default=1000, help="random keypoints per fragment")
    ap.add_argument("--isas", default="native,AVX2", help="native (no cap) or ONEDNN_MAX_CPU_ISA values")
    ap.add_argument("--precisions", default="fp32,int8")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None, help="JSON file for the results")
    args = ap.parse_args(argv)
    from mvdesc.model_file import resolve_checkpoint

    checkpoint = str(resolve_checkpoint(args.checkpoint))
    clouds = [str(Path(args.fragments) / f"cloud_bin_{k}.ply") for k in args.names.split(",")]
    setups = [(p, i) for p in args.precisions.split(",") for i in args.isas.split(",")]
    times: dict[tuple[str, str], list[float]] = {s: [] for s in setups}
    kernels: dict[tuple[str, str], Counter] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for p, i in setups:  # interleaved: drift in the machine's speed hits every set-up alike
                row = _run(checkpoint, p, i, args.keypoints, clouds, Path(tmp) / f"{p}-{i}.npz")
                if row["precision"] != p:
                    raise SystemExit(f"asked for {p}, ran {row['precision']}")
                times[(p, i)].append(row["network_s"])
                kernels[(p, i)] = row["kernels"]
        ref = np.load(Path(tmp) / f"{setups[0][0]}-{setups[0][1]}.npz")
        rows = []
        for p, i in setups:
            got = np.load(Path(tmp) / f"{p}-{i}.npz")
            cos = np.concatenate([(got[k] * ref[k]).sum(1) for k in sorted(ref.files)])
            n = len(cos)
            rows.append({"precision": p, "isa": i, "network_s": times[(p, i)],
                         "ms_per_keypoint": 1000 * min(times[(p, i)]) / n, "cosine_median": float(np.median(cos)),
                         "cosine_min": float(cos.min()), "kernels": kernels[(p, i)]})
    report = {"cpu": _cpu(), "keypoints": args.keypoints * len(clouds), "reference": f"{setups[0][0]} / {setups[0][1]}",
              "rows": rows}
    print(report["cpu"])
    print(f"| precision / kernels | network ms per keypoint (best of {args.repeats}) | cosine to {report['reference']}, "
          "median / min | OpenVINO kernels |")
    print("| --- | --- | --- | --- |")
    for r in rows:
        ker = ", ".join(f"{v} {k}" for k, v in sorted(r["kernels"].items()))
        print(f"| {r['precision']} / {r['isa']} | {r['ms_per_keypoint']:.3f} | {r['cosine_median']:.5f} / "
              f"{r['cosine_min']:.5f} | {ker} |")
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
