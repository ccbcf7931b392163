"""Descriptors of rotated scans: the keypoint frame from the data (``DescribeOptions(frame="local")``,
``--frame local``) against the checkpoint's up vector (``frame="up"``), with the weights as they are
(the model's own frame, ``ModelConfig.frame``, is the one marked "the model's").

The default frame at a keypoint (the viewpoints' azimuth and the cameras' roll) follows the
checkpoint's ``up`` vector in the cloud's own frame, (0, -1, 0): consistent across upright scans,
arbitrary across rotated ones. The local frame takes the major axis of the drawn points within
``--radius`` of the keypoint, projected on its tangent plane, signed toward the side most of them
lie on (:func:`mvdesc.ops.frames.tangent_axes`, as SHOT's frame is).

Runs the 3DMatch protocol on the held-out simulated rooms that ``benchmarks/heldout_synth.py``
makes (``OUT/data`` of that script; never trained or validated on), plain and rotated, both
frames, on the same seeded keypoints:

    python -m benchmarks.studies.local_frame --data /work/heldout/data --out /work/exp/frame --radius 0.3

``--benchmark 3DMatch --gt-root ../shared/data/3dmatch/benchmarks/3DMatch --keypoints 1000`` on the
fused Kitchen fragments gives the same rows there (the benchmark's seeded keypoints files).
Prints one row per (variant, frame) and writes them to OUT/local_frame.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from benchmarks.common import print_table, write_json
from mvdesc.checkpoint import load_model
from mvdesc.evaluation import EvalConfig, Variant, evaluate
from mvdesc.evaluation.methods import MVDescDescriber
from mvdesc.inference import DescribeOptions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the held-out rooms (benchmarks/heldout_synth.py's OUT/data)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--checkpoint", default="model/mvdesc/weights/default.safetensors")
    ap.add_argument("--radius", type=float, default=0.3, help="the local frame's neighbourhood (m)")
    ap.add_argument("--keypoints", type=int, default=250)
    ap.add_argument("--benchmark", default="custom", help="a 3DMatch-protocol benchmark name (with --gt-root)")
    ap.add_argument("--gt-root", default=None, help="gt.log / gt.info root when not beside the fragments")
    ap.add_argument("--frames", default="up,local", help="which frames to run, comma-separated (up, local)")
    args = ap.parse_args()
    lm = load_model(args.checkpoint)
    own = lambda frame: " (the model's)" if lm.model.cfg.frame == frame else ""  # noqa: E731
    today = MVDescDescriber(lm, DescribeOptions(frame="up"), name="up frame" + own("up"))
    proto = MVDescDescriber(lm, DescribeOptions(frame="local", frame_radius=args.radius),
                            name=f"local frame, {args.radius:g} m" + own("local"))
    frames = args.frames.split(",")
    if not frames or set(frames) - {"up", "local"}:
        ap.error(f"--frames takes up and/or local, got {args.frames!r}")
    describers = [d for f, d in (("up", today), ("local", proto)) if f in frames]
    rows = []
    for vname, variant in (("plain", Variant()), ("rotated", Variant("rotated", seed=0))):
        for d in describers:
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
