"""Make a training run's checkpoint the package's bundled default (model/mvdesc/weights/default.safetensors).

usage: python scripts/bundle_checkpoint.py RUN_DIR --data-recipe TEXT [--results RESULTS.json] [--checkpoint NAME] [--out PATH]

The tensors are written unchanged (same sha256). The metadata is the run's own (steps, time,
hardware, config, validation) with machine-specific paths removed, plus:
``trained_on`` (how the data was made, from --data-recipe: the `mvdesc synth` commands), a
``license`` line and, with --results, the redkitchen benchmark's summary rows
(the results.json of `python -m benchmarks.redkitchen_benchmark`) so `mvdesc info` shows them.
It refuses a run whose lineage is not ours: a run may start (``mvdesc train --init``) from an
earlier checkpoint of ours, and every checkpoint in the chain must come from ``mvdesc train``, the
chain beginning from scratch, or from ``mvdesc distill`` with a teacher that is one of the bundled
checkpoints (``model/mvdesc/weights/``, by id) whose own lineage passes the same test (never the
published weights, nothing distilled from them).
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


def bundled_teachers(folder: Path = DEFAULT_CHECKPOINT.parent) -> dict[str, dict]:
    """The bundled checkpoints' metadata by model id (``mvdesc-<digest>``): the teachers a
    distilled checkpoint of ours may have."""
    from mvdesc.model_file import read_model_file

    out = {}
    for path in sorted(folder.glob("*.safetensors")):
        mf = read_model_file(path)
        out[mf.model_id] = mf.meta
    return out


def ours(meta: dict, teachers: dict[str, dict] | None = None, _seen: frozenset = frozenset()) -> bool:
    """Every checkpoint in the lineage made by ``mvdesc train`` (the first from scratch) or by
    ``mvdesc distill`` from a teacher among ``teachers`` (id -> metadata; default: the bundled
    checkpoints) whose own lineage is ours. A distilled student starts from its teacher's
    tensors or from random ones, so it needs no earlier checkpoint of its own. A ``mvdesc train``
    run with a teacher (``teacher=``: its loss pulls toward the teacher's descriptors) is held to
    the same rule for that teacher."""
    teachers = bundled_teachers() if teachers is None else teachers
    chain = lineage(meta)
    for m in chain:
        if m.get("source") not in ("mvdesc distill", "mvdesc train"):
            return False
        if m.get("source") == "mvdesc distill" or "teacher" in m:
            tid = m.get("teacher")
            if tid not in teachers or tid in _seen or not ours(teachers[tid], teachers, _seen | {tid}):
                return False
    return chain[-1].get("source") == "mvdesc distill" or not chain[-1].get("init")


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
              "ours that did, or be distilled from a bundled checkpoint of ours (lineage: "
              + " <- ".join(str(m.get("source")) for m in lineage(meta)) + ")",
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
