"""The held-out low-overlap benchmark: simulated rooms of a seed no checkpoint was trained or
validated on, their pairs of 10-30 % overlap, registered by several estimator settings on the same
descriptors and keypoints, plain and with every fragment turned at random ("rotated").

1. The rooms (``mvdesc synth DATA --seed SEED --scenes S --fragments-per-scene F --min-overlap 0.1``,
   made here when missing; ``--image-scale`` for a cheaper recipe); only complete scenes (with
   ``synth.json``) are used, and pairs whose ``gt_overlap.log`` overlap is in [``--min-overlap``,
   ``--max-overlap``).
2. 5000 seeded keypoints per fragment in random order beside it (``cloud_bin_k.keypts.npy``, as the
   Kitchen benchmark's), each fragment described once at the largest count a setting asks for
   through the evaluation's descriptor cache (``mvdesc.evaluation.cache.fragment_descriptors``: the
   cache ``mvdesc eval`` writes, ``OUT/cache``); smaller counts are prefixes.
3. Every pair with every setting (``benchmarks.lowoverlap.parse_setting``) on ``register``'s own
   path: the estimator, ICP on the canonical samples, the success rule (source = fragment j, target
   = i). A pair counts as registered when ``register`` reports success and its pose is within 15
   degrees and 30 cm of the truth (``mvdesc eval``'s rule for pairs without gt.info; synth writes
   none). The rule's errors are counted too: wrong poses reported as success, right poses rejected.
4. Each setting against ``--reference`` pair by pair (``benchmarks.tools.paired_compare.compare``:
   a bootstrap 95 % interval of the recall difference, the sign test), per variant and over both.

    python -m benchmarks.heldout_lowoverlap --data /work/runs3/c/test5151 --out /work/runs3/c/test-out \\
        --settings ransac/mutual,sc2/both --reference ransac/mutual   # the test split: seed 5151, 3 rooms x 32, half-scale frames

OUT/results.json holds every pair row in ``paired_compare``'s layout (runs ``VARIANT/SETTING``,
method ``mvdesc``), so ``python -m benchmarks.tools.paired_compare OUT/results.json OUT/results.json
--runs plain/ransac/mutual:plain/sc2/both --keys success_all`` gives the same comparison;
OUT/results.md the tables. Prints the tables, naming the CPU. Each (variant, scene, setting)'s rows
are kept under OUT/rows as they are done, so the same command resumes an interrupted run (and a
setting added later registers only itself); their wall times are then those of the runs that made them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.common import machine, print_table, write_json
from benchmarks.lowoverlap import judge, low_overlap_pairs, parse_setting, summarise
from benchmarks.redkitchen_benchmark import ensure_keypoints
from benchmarks.studies.success_rule import candidate
from benchmarks.tools.paired_compare import compare
from mvdesc.evaluation import PROFILES, EvalConfig, MVDescDescriber, Variant
from mvdesc.evaluation.cache import fragment_descriptors
from mvdesc.inference import DescribeOptions
from mvdesc.io import read_cloud
from mvdesc.io.atomic import write_text
from mvdesc.registration import IcpOptions, register, rotation_error_deg, translation_error
from mvdesc.threedmatch import find_scenes, read_gt_overlap

METHOD = "mvdesc"
# the success rule's own reasons: the estimator found a consensus, the rule turned it down
RULE_REASONS = ("insufficient_evidence", "ambiguous_symmetry")


def make_rooms(args) -> list[str]:
    """The complete scenes of the recipe under ``--data`` (made with ``mvdesc synth`` when missing)."""
    data = Path(args.data)
    names = [f"synth-s{args.seed}-{i:04d}" for i in range(args.scenes)]
    if args.make and not all((data / n / "synth.json").is_file() for n in names):
        exe = str(Path(sys.executable).with_name("mvdesc"))
        subprocess.run([exe, "synth", str(data), "--seed", str(args.seed), "--scenes", str(args.scenes), "--fragments-per-scene",
                        str(args.fragments_per_scene), "--min-overlap", str(args.min_overlap), "--image-scale",
                        str(args.image_scale)], check=True)
    return [n for n in names if (data / n / "synth.json").is_file()]


def pair_row(scene, i: int, j: int, overlap: float, fi, fj, clouds: dict, setting, voxel: float) -> dict:
    """One registration of pair (i, j) (source j, target i) by ``setting`` on the described keypoints."""
    n = setting.keypoints
    truth_v = fi.rotation @ scene.gt[(i, j)] @ np.linalg.inv(fj.rotation)
    opts = setting.options
    t0 = time.perf_counter()
    reg = register(fj.coords[:n], fi.coords[:n], fj.descriptors[:n], fi.descriptors[:n], opts,
                   IcpOptions(distance=opts.distance, voxel=voxel), source_cloud=clouds[j], target_cloud=clouds[i],
                   rule=setting.rule, voxel=voxel)
    seconds = time.perf_counter() - t0
    t = candidate(reg)  # the pose before the verdict, also when the rule turned it down
    err = None if t is None else (rotation_error_deg(t, truth_v), translation_error(t, truth_v))
    reported, consensus = reg.success, reg.reason is None or reg.reason in RULE_REASONS
    hyps = reg.extra.get("estimator", {}).get("verification")
    chosen_t = None if hyps is None else np.array(hyps["hypotheses"][hyps["chosen"]]["transformation"])
    return {"scene": scene.name, "i": i, "j": j, "overlap": overlap, **judge(reported, err, consensus),
            "rotation_error_deg": None if err is None else err[0], "translation_error_m": None if err is None else err[1],
            "reason": reg.reason, "candidates": int(reg.num_correspondences),
            "seconds": seconds, "estimator_s": reg.timing_s.get("estimator", 0.0),
            "verification_s": reg.timing_s.get("verification", 0.0),
            # what the ambiguity test and the choice among hypotheses would see (benchmarks.lowoverlap.ambiguity_grid)
            "evidence": reg.evidence, "hypotheses": None if hyps is None else {"chosen": hyps["chosen"], "rows": [
                {**{k: h[k] for k in ("support", "overlap", "free_space", "passes")},
                 "error": [rotation_error_deg(np.array(h["transformation"]), truth_v),
                           translation_error(np.array(h["transformation"]), truth_v)],
                 "from_chosen": [rotation_error_deg(np.array(h["transformation"]), chosen_t),
                                 translation_error(np.array(h["transformation"]), chosen_t)]} for h in hyps["hypotheses"]]}}


def run(args) -> dict:
    settings = [parse_setting(s) for s in args.settings.split(",") if s]
    names = [s.name for s in settings]
    if args.reference not in names:
        sys.exit(f"error: --reference {args.reference!r} is not one of --settings")
    kp_max = max(s.keypoints or args.keypoints for s in settings)
    settings = [s if s.keypoints else replace(s, keypoints=args.keypoints) for s in settings]
    scene_names = make_rooms(args)
    if not scene_names:
        sys.exit(f"error: no complete scene of seed {args.seed} under {args.data}")
    from mvdesc.checkpoint import load_model

    profile = PROFILES["custom"]  # mvdesc eval's on simulated rooms
    describer = MVDescDescriber(load_model(args.checkpoint), DescribeOptions(radius=profile.radius, dist_factor=profile.dist_factor,
                                                                             precision=args.precision))
    voxel = describer.voxel_size or 0.025
    out = Path(args.out)
    cache = Path(args.cache or args.out)
    runs: dict[str, dict] = {}
    selected = []
    t_describe = t_register = 0.0
    for scene in find_scenes(args.data, only=scene_names):
        overlaps = read_gt_overlap(scene.folder / "gt_overlap.log")
        pairs = low_overlap_pairs(overlaps, scene.gt, args.min_overlap, args.max_overlap)
        if args.max_pairs_per_scene:
            pairs = pairs[:: max(1, -(-len(pairs) // args.max_pairs_per_scene))]
        selected += [[scene.name, i, j, o] for i, j, o in pairs]
        needed = sorted({k for i, j, _ in pairs for k in (i, j)})
        ensure_keypoints(scene.folder, needed, zlib.crc32(scene.name.encode()))
        for kind in args.variants.split(","):
            variant = Variant("rotated") if kind == "rotated" else Variant()
            # each (variant, scene, setting)'s rows are kept as they are done: a rerun resumes
            saved = {s.name: out / "rows" / kind / scene.name / (s.name.replace("/", "_") + ".json") for s in settings}
            todo = [s for s in settings if not saved[s.name].is_file()]
            if todo:
                cfg = EvalConfig(keypoints=kp_max, variant=variant, cache_dir=str(cache))
                t0 = time.perf_counter()
                frags = {k: fragment_descriptors(describer, scene, k, cfg, cache) for k in needed}
                t_describe += time.perf_counter() - t0
                clouds = {k: variant.apply(scene.name, k, read_cloud(scene.fragments[k]), np.zeros(0, dtype=np.int64))[0].points
                          for k in needed}
            for s in settings:
                rows = runs.setdefault(f"{kind}/{s.name}", {"methods": {METHOD: {"pairs": []}}})["methods"][METHOD]["pairs"]
                if s in todo:
                    t0 = time.perf_counter()
                    new = [pair_row(scene, i, j, o, frags[i], frags[j], clouds, s, voxel) for i, j, o in pairs]
                    t_register += time.perf_counter() - t0
                    saved[s.name].parent.mkdir(parents=True, exist_ok=True)
                    write_text(saved[s.name], json.dumps(new))
                else:
                    new = json.loads(saved[s.name].read_text())
                rows += new
            print(f"{scene.name} {kind}: {len(pairs)} pairs x {len(settings)} settings "
                  f"(describe {t_describe:.0f} s, register {t_register:.0f} s so far)", file=sys.stderr, flush=True)
    return {"settings": names, "keypoints": {s.name: s.keypoints for s in settings}, "pairs": selected, "runs": runs,
            "wall_s": {"describe": t_describe, "register": t_register}, "describer": describer.key}


def tables(res: dict, reference: str, variants: list[str], seed: int) -> tuple[list[dict], list[dict]]:
    """The per-setting summary and the paired comparisons against ``reference`` (per variant and
    over every variant, a pair then being (scene/variant, i, j))."""
    summary = [{"variant": v, "setting": s, "keypoints": res["keypoints"][s], **summarise(res["runs"][f"{v}/{s}"]["methods"][METHOD]["pairs"])}
               for v in variants for s in res["settings"]]
    merged = {"runs": {f"all/{s}": {"methods": {METHOD: {"pairs": [
        {**r, "scene": f"{r['scene']}/{v}"} for v in variants for r in res["runs"][f"{v}/{s}"]["methods"][METHOD]["pairs"]]}}}
        for s in res["settings"]}}
    comparisons = []
    for s in res["settings"]:
        if s == reference:
            continue
        for v in [*variants, "all"] if len(variants) > 1 else variants:
            src = merged if v == "all" else res
            c = compare(src, src, f"{v}/{reference}", f"{v}/{s}", METHOD, "success_all", seed)
            comparisons.append({"variant": v, "A": reference, "B": s, "pairs": c["pairs"], "A %": round(100 * c["mean_a"], 2),
                                "B %": round(100 * c["mean_b"], 2), "B - A": f"{100 * c['mean_difference']:+.2f}",
                                "95 % interval": "[{:+.2f}, {:+.2f}]".format(*(100 * x for x in c["interval"])),
                                "B higher / lower / equal": f"{c['b_higher']} / {c['b_lower']} / {c['equal']}",
                                "sign test p": f"{c['sign_test_p']:.3g}", "excludes zero": c["interval"][0] > 0 or c["interval"][1] < 0,
                                "raw": c})
    return summary, comparisons


def markdown(rows: list[dict], cols: list[str]) -> str:
    return "\n".join(["| " + " | ".join(cols) + " |", "|" + " --- |" * len(cols)]
                     + ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the rooms' folder (mvdesc synth's OUT)")
    ap.add_argument("--out", required=True, help="results (and the descriptor cache, unless --cache)")
    ap.add_argument("--cache", default=None, help="the descriptor cache's root (CACHE/cache/...; share it between runs)")
    ap.add_argument("--seed", type=int, default=5151, help="the rooms' seed (never one trained or validated on)")
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--fragments-per-scene", type=int, default=32)
    ap.add_argument("--image-scale", type=float, default=0.5, help="synth's camera resolution factor (1: the 3DMatch recipe)")
    ap.add_argument("--no-make", dest="make", action="store_false", help="use the complete scenes there, make none")
    ap.add_argument("--min-overlap", type=float, default=0.1)
    ap.add_argument("--max-overlap", type=float, default=0.3)
    ap.add_argument("--max-pairs-per-scene", type=int, default=0, help="every k-th pair so that at most this many remain (0: all)")
    ap.add_argument("--checkpoint", default=None, help="default: the bundled default")
    ap.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16", "int8"],
                    help="the network's precision (mvdesc.engines; int8: shipped for the bundled default, made first for others)")
    ap.add_argument("--keypoints", type=int, default=1000, help="per fragment, for settings without @N")
    ap.add_argument("--variants", default="plain,rotated")
    ap.add_argument("--settings", default="ransac/mutual,sc2/both")
    ap.add_argument("--reference", default="ransac/mutual", help="the setting every other is compared with (A)")
    ap.add_argument("--compare-seed", type=int, default=0, help="the bootstrap's seed")
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = run(args)
    variants = args.variants.split(",")
    summary, comparisons = tables(res, args.reference, variants, args.compare_seed)
    info = machine()
    print(f"CPU: {info.get('cpu')} ({info.get('cpu_features')}), load {info.get('load_average')}")
    scols = list(summary[0])
    ccols = [c for c in comparisons[0] if c not in ("raw", "excludes zero")] if comparisons else []
    print_table(summary, scols)
    print()
    if comparisons:
        print_table(comparisons, ccols)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "results.md", f"CPU: {info.get('cpu')}, {info.get('date')}\n\n" + markdown(summary, scols) + "\n"
                                    + (markdown(comparisons, ccols) if comparisons else ""))
    write_json(out / "results.json", {"config": vars(args), **res, "summary": summary, "comparisons": comparisons,
                                      "seconds": time.perf_counter() - t0})


if __name__ == "__main__":
    main()
