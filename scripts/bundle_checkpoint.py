"""Make a training run's checkpoint the package's bundled default (model/mvdesc/weights/default.safetensors).

usage: python scripts/bundle_checkpoint.py RUN_DIR --data-recipe TEXT [--results RESULTS.json] [--checkpoint NAME] [--out PATH]

The tensors are written unchanged (same sha256). The metadata is the run's own (steps, time,
hardware, config, validation) with machine-specific paths removed, plus:
``trained_on`` (how the data was made, from --data-recipe: the `mvdesc synth` commands), a
``license`` line and, with --results, the redkitchen benchmark's summary rows
(the results.json of `python -m benchmarks.redkitchen_benchmark`) so `mvdesc info` shows them.
It refuses a run whose lineage is not ours: a run may start (``mvdesc train --init``) from an
earlier checkpoint of ours, but every checkpoint in the chain must come from ``mvdesc train`` and
the chain must begin from scratch (never the published weights, nothing distilled from them).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mvdesc.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, save_checkpoint


def strip_paths(meta: dict) -> dict:
    """The run's metadata (and that of the checkpoints it started from) without absolute paths
    of the machine it ran on."""
    meta = json.loads(json.dumps(meta))
    data = meta.get("data", {})
    if "root" in data:
        data["root"] = Path(data["root"]).name
    if isinstance(meta.get("trained_on"), str) and meta["trained_on"].startswith("/"):
        meta["trained_on"] = Path(meta["trained_on"].split(" ", 1)[0]).name + " " + meta["trained_on"].split(" ", 1)[-1]
    meta.get("hardware", {}).pop("platform", None)
    init = meta.get("init") or {}
    if "path" in init:
        init["path"] = Path(init["path"]).name
    if isinstance(init.get("meta"), dict):
        init["meta"] = strip_paths(init["meta"])
    return meta


def lineage(meta: dict) -> list[dict]:
    """The checkpoint's metadata, then that of the checkpoint it was initialised from, and so on."""
    chain = [meta]
    while (meta.get("init") or {}).get("meta"):
        meta = meta["init"]["meta"]
        chain.append(meta)
    return chain


def ours(meta: dict) -> bool:
    """Every checkpoint in the lineage made by ``mvdesc train``, the first from scratch."""
    chain = lineage(meta)
    return all(m.get("source") == "mvdesc train" for m in chain) and not chain[-1].get("init")


def benchmark_summary(path: Path) -> dict:
    """The benchmark's summary rows (one per run and method), scalars only."""
    res = json.loads(path.read_text())
    rows = [{k: v for k, v in row.items() if not isinstance(v, (list, dict))} for row in res["summary"]]
    args = {k: v for k, v in res.get("args", {}).items() if k in ("keypoints", "seed", "ransac_iterations", "precision")}
    return {"redkitchen_benchmark": {"rows": rows, "settings": args}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("--data-recipe", required=True, help="How the training data was made (the mvdesc synth commands).")
    ap.add_argument("--results", type=Path, default=None, help="redkitchen benchmark results.json of this checkpoint")
    ap.add_argument("--checkpoint", default="last.safetensors")
    ap.add_argument("--out", type=Path, default=DEFAULT_CHECKPOINT)
    args = ap.parse_args()

    lm = load_checkpoint(args.run / "checkpoints" / args.checkpoint)
    meta = strip_paths(lm.meta)
    if not ours(meta):
        print("error: the bundled default must come from mvdesc train, from scratch or from earlier checkpoints of "
              "ours that did (lineage: " + " <- ".join(str(m.get("source")) for m in lineage(meta)) + ")",
              file=sys.stderr)
        return 2
    meta["trained_on"] = args.data_recipe
    meta["license"] = "same as the mvdesc code; trained only on procedurally generated scans"
    if args.results:
        meta["metrics"] = dict(meta.get("metrics", {}), **benchmark_summary(args.results))
    digest = save_checkpoint(lm.model, args.out, meta)
    assert digest == lm.sha256
    print(f"{args.out}: {digest[:12]}, {meta['steps']} steps, {meta['train_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
