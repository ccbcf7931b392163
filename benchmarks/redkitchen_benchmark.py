"""The 3DMatch Kitchen benchmark on data nobody here made: fuse the raw redkitchen frames into the
official test fragments 0-18, then evaluate on the official 3DMatch and 3DLoMatch ground truth.

Steps (each resumable: rerun the same command after an interruption):
1. ``mvdesc.fusion.fuse_scene`` (the benchmark's recipe) -> FUSED/7-scenes-redkitchen/cloud_bin_k.ply;
2. 5000 seeded random keypoints per fragment, in random order, saved beside the fragments as
   ``cloud_bin_k.keypts.npy`` (the benchmark convention); every smaller count uses a prefix of them;
3. ``mvdesc.evaluation.evaluate`` per benchmark (3DMatch, 3DLoMatch) and variant (plain, rotated)
   for the methods (published weights, Open3D FPFH, the LMVCNN rule) on the same keypoints, with
   the sample-size curve (250 / 500 / 1000 / 2500 / 5000: prefixes, descriptors computed once for
   the largest); descriptors cached in OUT/cache (shared by both benchmarks);
4. OUT/results.json (every run's full results: per-pair inlier ratios, correct counts,
   registration outcomes; aggregates; the sample-size curves; wall times) and OUT/results.md
   (the Kitchen tables, the paper's row beside ours).

Protocol: tau1 = 0.10 m, FMR = share of pairs with inlier ratio > tau2 (strict) at tau2 = 0.05 and
0.2, mutual nearest neighbours; registration = RANSAC on the mutual matches of the keypoints
(0.05 m, ransac_n 3, --ransac-iterations), recall over non-consecutive pairs with gt.info
(eps <= 0.04); RRE/RTE: mean over the successful registration pairs and median over all of them.

usage:
  python -m benchmarks.redkitchen_benchmark --shared ../shared --checkpoint ../shared/weights/mvdesc-3dmatch
  python -m benchmarks.redkitchen_benchmark ... --keypoints 1000 --methods mvdesc,fpfh --fragments 0-5 --variants plain
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import print_table, write_json
from mvdesc.evaluation import PROFILES, EvalConfig, FPFHDescriber, MVDescDescriber, NoEvaluablePairs, Variant, evaluate, lmvcnn_describer
from mvdesc.fusion import FusionParams, fuse_scene
from mvdesc.inference import DescribeOptions
from mvdesc.io import read_cloud
from mvdesc.io.atomic import save_npy
from mvdesc.threedmatch import parse_fragments

SCENE = "7-scenes-redkitchen"
KEYPOINTS_PER_FRAGMENT = 5000  # the benchmark convention; smaller counts use prefixes
SAMPLE_SIZES = (250, 500, 1000, 2500, 5000)
# The MVDesc paper's per-scene "Kitchen" row (3DMatch, 5000 keypoints; shared/docs/3dmatch-fragments.md)
PAPER_KITCHEN = {
    "mvdesc": {"fmr_0.05": 0.994, "fmr_0.2": 0.895, "correct": 380.0},
    "fpfh": {"fmr_0.05": 0.502, "fmr_0.2": 0.087, "correct": 104.0},
}


def ensure_keypoints(scene_dir: Path, fragments: list[int], seed: int) -> dict[int, str]:
    """``cloud_bin_k.keypts.npy``: 5000 distinct random indices (random order, so any prefix is a
    random subset), seeded by (seed, k); kept when already there. Returns {k: status}."""
    status = {}
    for k in fragments:
        path = scene_dir / f"cloud_bin_{k}.keypts.npy"
        n = len(read_cloud(scene_dir / f"cloud_bin_{k}.ply"))
        want = min(KEYPOINTS_PER_FRAGMENT, n)
        if path.is_file():
            kp = np.load(path)
            if kp.ndim == 1 and len(kp) == want and kp.max() < n:
                status[k] = "kept"
                continue
        kp = np.random.default_rng([seed, k]).choice(n, size=want, replace=False).astype(np.int64)
        save_npy(path, kp)
        status[k] = "written"
    return status


def make_describers(methods: list[str], checkpoint: str | None, device: str, precision: str,
                    voxel_size: float | None = None):
    profile = PROFILES["3DMatch"]
    options = DescribeOptions(radius=profile.radius, dist_factor=profile.dist_factor, precision=precision, device=device,
                              voxel_size=voxel_size)
    out = {}
    lm = None
    if {"mvdesc", "lmvcnn"} & set(methods):
        if not checkpoint:
            sys.exit("error: --checkpoint is needed for the mvdesc and lmvcnn methods")
        from mvdesc.checkpoint import load_model

        lm = load_model(checkpoint, device=device)
    for m in methods:
        if m == "mvdesc":
            out[m] = MVDescDescriber(lm, options)
        elif m == "lmvcnn":
            out[m] = lmvcnn_describer(lm, options)
        elif m == "fpfh":
            out[m] = FPFHDescriber(voxel=profile.fpfh_voxel, radius=profile.fpfh_radius)
        else:
            sys.exit(f"error: unknown method {m!r} (mvdesc, fpfh, lmvcnn)")
    return out


def _pct(v) -> str:
    return "–" if v is None or v != v else f"{100 * v:.1f}"


def _num(v, fmt="{:.1f}") -> str:
    return "–" if v is None else fmt.format(v)


def _open3d_pair(job: tuple) -> dict:
    """Open3D's own pipeline on one pair (source = fragment j, target = i), in the variant's frames."""
    from mvdesc.baselines import open3d_global_registration
    from mvdesc.evaluation import metrics as M

    scene_name, i, j, path_i, path_j, truth, info, variant, seed = job
    clouds = {}
    for k, path in ((i, path_i), (j, path_j)):
        pc = read_cloud(path)
        clouds[k] = variant.apply(scene_name, k, pc, np.zeros(0, dtype=np.int64))
    res = open3d_global_registration(clouds[j][0].points, clouds[i][0].points, seed=seed)
    estimate = np.linalg.inv(clouds[i][2]) @ res["transformation"] @ clouds[j][2]  # back to the fragments' frames
    ok, rule, value = M.registration_success(estimate, truth, info)
    return {"scene": scene_name, "i": i, "j": j, "registration_pair": M.is_registration_pair(i, j), "success": bool(ok),
            "success_rule": rule, "error_value": value, "rotation_error_deg": M.rotation_error_deg(estimate, truth),
            "translation_error_m": M.translation_error(estimate, truth), "seconds": res["timing_s"]["total"]}


def open3d_run(fused_root: Path, gt_root: Path, variant: Variant, fragments: list[int], jobs: int, seed: int,
               out: Path) -> dict | None:
    """Registration recall of Open3D's global-registration pipeline on the benchmark's pairs
    (resumable: finished pairs are kept in ``out``). Returns the runner's result layout."""
    import json
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from mvdesc.evaluation.metrics import compute_scene_mean, compute_summary
    from mvdesc.threedmatch import find_scenes

    done = json.loads(out.read_text()) if out.is_file() else {}
    per_scene, pair_rows = {}, []
    for sc in find_scenes(fused_root, str(gt_root), [SCENE]):
        sc.fragments = {k: v for k, v in sc.fragments.items() if k in set(fragments)}
        pairs, _ = sc.pairs()
        todo = [(sc.name, i, j, sc.fragments[i], sc.fragments[j], sc.gt[(i, j)], sc.info.get((i, j)), variant, seed)
                for i, j in pairs if f"{i}-{j}" not in done]
        if todo:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(jobs, mp_context=ctx) if jobs > 1 else _Serial() as pool:
                for row in pool.map(_open3d_pair, todo):
                    done[f"{row['i']}-{row['j']}"] = row
                    out.parent.mkdir(parents=True, exist_ok=True)
                    out.write_text(json.dumps(done))
        rows = [done[f"{i}-{j}"] for i, j in pairs]
        for r in rows:  # the runner's summary reads these keys; this pipeline has no keypoint matching
            r.update(matches=0, correct=0, inlier_ratio=float("nan"))
        if rows:
            per_scene[sc.name] = compute_summary(rows)
            pair_rows += rows
    if not per_scene:
        return None
    return {"methods": {OPEN3D_NAME: {"average": compute_scene_mean(per_scene), "scenes": per_scene, "pairs": pair_rows,
                                      "ms_per_keypoint": {"total": float("nan")}}}}


OPEN3D_NAME = "Open3D global registration (FPFH on every 2.5 cm voxel + RANSAC + ICP)"


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def map(self, fn, items):
        return map(fn, items)


class _Open3DMethod:
    name = OPEN3D_NAME


def summary_rows(runs: dict, methods: dict) -> list[dict]:
    rows = []
    for run_name, res in runs.items():
        for key, d in methods.items():
            m = res["methods"].get(d.name)
            if m is None:
                continue
            a = m["average"]
            rows.append({"run": run_name, "method": key, "pairs": a["pairs"], "FMR@0.05": _pct(a["fmr_0.05"]),
                         "FMR@0.2": _pct(a["fmr_0.2"]), "IR": _pct(a["inlier_ratio"]), "correct": _num(a["correct"]),
                         "RR": _pct(a["registration_recall"]), "reg pairs": a["registration_pairs"],
                         "RRE deg (succ.)": _num(a.get("rre_deg_successful"), "{:.2f}"),
                         "RTE cm (succ.)": _num(None if a.get("rte_m_successful") is None else 100 * a["rte_m_successful"]),
                         "ms/kp": _num(m["ms_per_keypoint"]["total"])})
            if key == "open3d":  # a registration pipeline: no keypoint matches to score
                rows[-1].update({"FMR@0.05": "–", "FMR@0.2": "–", "IR": "–", "correct": "–", "ms/kp": "–"})
        if run_name == "3DMatch/plain":
            for key, paper in PAPER_KITCHEN.items():
                if key in methods:
                    rows.append({"run": run_name, "method": f"{key} (paper)", "FMR@0.05": _pct(paper["fmr_0.05"]),
                                 "FMR@0.2": _pct(paper["fmr_0.2"]), "correct": _num(paper["correct"])})
    return rows


def curve_rows(runs: dict, methods: dict) -> list[dict]:
    rows = []
    for run_name, res in runs.items():
        for key, d in methods.items():
            m = res["methods"].get(d.name)
            for n, c in sorted((m or {}).get("sample_sizes", {}).items(), key=lambda kv: int(kv[0])):
                a = c["average"]
                rows.append({"run": run_name, "method": key, "keypoints": n, "FMR@0.05": _pct(a["fmr_0.05"]),
                             "FMR@0.2": _pct(a["fmr_0.2"]), "IR": _pct(a["inlier_ratio"]), "correct": _num(a["correct"]),
                             "RR": _pct(a["registration_recall"])})
    return rows


def markdown(rows: list[dict], curve: list[dict], wall: dict, args) -> str:
    def table(rs, cols):
        out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        out += ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in rs]
        return out

    cols = ["run", "method", "pairs", "FMR@0.05", "FMR@0.2", "IR", "correct", "RR", "reg pairs", "RRE deg (succ.)",
            "RTE cm (succ.)", "ms/kp"]
    lines = [f"# {SCENE}: fused fragments {args.fragments}, {args.keypoints} keypoints per fragment", "",
             "Paper rows: the MVDesc paper's per-scene Kitchen numbers (5000 keypoints).", ""]
    lines += table(rows, cols)
    if curve:
        lines += ["", "## Sample-size curve (prefixes of the same keypoints)", ""]
        lines += table(curve, ["run", "method", "keypoints", "FMR@0.05", "FMR@0.2", "IR", "correct", "RR"])
    lines += ["", "Wall time (s): " + ", ".join(f"{k} {v:.0f}" for k, v in wall.items())]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--checkpoint", default=None, help="Published weights folder or .safetensors (mvdesc, lmvcnn).")
    ap.add_argument("--out", default="out/redkitchen")
    ap.add_argument("--fused", default=None, help="Fused fragments root (default OUT/fragments); resumable.")
    ap.add_argument("--fragments", default="0-18")
    ap.add_argument("--keypoints", type=int, default=5000)
    ap.add_argument("--sample-sizes", default=",".join(map(str, SAMPLE_SIZES)), help="'' for none")
    ap.add_argument("--methods", default="mvdesc,fpfh,lmvcnn",
                    help="mvdesc, fpfh, lmvcnn (on the benchmark's keypoints), open3d (Open3D's own pipeline: RR only)")
    ap.add_argument("--benchmarks", default="3DMatch,3DLoMatch")
    ap.add_argument("--variants", default="plain,rotated",
                    help="plain, rotated, voxel (fragments at 2.5 cm, keypoints drawn from them), voxel-moved "
                         "(fragments at 2.5 cm, the plain keypoints moved to their cell's point)")
    ap.add_argument("--ransac-iterations", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--estimator", default="ransac", choices=("ransac", "sc2"),
                    help="registration estimator (the protocol's: ransac)")
    ap.add_argument("--candidates", default="mutual", choices=("mutual", "both"),
                    help="the estimator's correspondences (the protocol's: mutual)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes for matching and RANSAC (same results)")
    ap.add_argument("--device", default="cpu", help="describe on cpu or cuda")
    ap.add_argument("--fusion-device", default="cpu")
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "int8"])
    ap.add_argument("--voxel-size", type=float, default=None,
                    help="canonical input sampling of mvdesc/lmvcnn, metres (default: the checkpoint's; 0: none)")
    args = ap.parse_args()

    t_start = time.perf_counter()
    shared = Path(args.shared)
    rgbd = shared / "data/3dmatch/rgbd" / SCENE
    gt_roots = {b: shared / "data/3dmatch/benchmarks" / b for b in args.benchmarks.split(",")}
    for p in [rgbd, *gt_roots.values()]:
        if not p.exists():
            sys.exit(f"error: {p} is missing (needs ../shared; pass --shared)")
    if args.jobs < 1:
        sys.exit("error: --jobs must be at least 1")
    if not 1 <= args.keypoints <= KEYPOINTS_PER_FRAGMENT:
        sys.exit(f"error: --keypoints must be in 1..{KEYPOINTS_PER_FRAGMENT}")
    out = Path(args.out)
    fused_root = Path(args.fused) if args.fused else out / "fragments"
    scene_dir = fused_root / SCENE
    fragments = sorted(set(parse_fragments(args.fragments)))
    sizes = sorted({int(n) for n in args.sample_sizes.split(",") if n.strip() and int(n) <= args.keypoints})

    # 1. fusion (resumable: fragments already fused with these settings are skipped)
    t0 = time.perf_counter()
    fusion = fuse_scene(rgbd, scene_dir, FusionParams(), fragments=fragments, device=args.fusion_device,
                        progress=lambda msg: print(f"fuse {msg}", file=sys.stderr, flush=True))
    wall = {"fusion": time.perf_counter() - t0}
    # 2. keypoints
    kp_status = ensure_keypoints(scene_dir, fragments, args.seed)
    # 3. evaluation
    methods = args.methods.split(",")
    with_open3d = "open3d" in methods
    describers = make_describers([m for m in methods if m != "open3d"], args.checkpoint, args.device, args.precision,
                                 args.voxel_size)
    runs = {}
    for variant_name in args.variants.split(","):
        variant = {"rotated": Variant("rotated", seed=args.seed), "voxel": Variant("voxel", seed=args.seed, voxel=0.025),
                   "voxel-moved": Variant("voxel", voxel=0.025, keypoints="moved"), "plain": Variant()}[variant_name]
        for bench, gt_root in gt_roots.items():
            name = f"{bench}/{variant_name}"
            print(f"== {name}", file=sys.stderr, flush=True)
            cfg = EvalConfig(benchmark=bench, keypoints=args.keypoints, variant=variant,
                             ransac_iterations=args.ransac_iterations, ransac_seed=args.seed,
                             estimator=args.estimator, candidates=args.candidates,
                             keypoint_seed=args.seed, gt_root=str(gt_root), scenes=[SCENE],
                             sample_sizes=sizes or None, cache_dir=str(out), fragments=fragments,
                             jobs=args.jobs)
            t0 = time.perf_counter()
            try:
                runs[name] = (evaluate(fused_root, list(describers.values()), cfg, out / f"{bench}-{variant_name}")
                              if describers else {"methods": {}})
            except NoEvaluablePairs:
                print(f"{name}: no ground-truth pair among fragments {args.fragments}; skipped", file=sys.stderr)
                continue
            wall[f"eval {name}"] = time.perf_counter() - t0
            if with_open3d:
                t0 = time.perf_counter()
                o3d_run = open3d_run(fused_root, gt_root, variant, fragments, args.jobs, args.seed,
                                     out / "open3d" / f"{bench}-{variant_name}.json")
                if o3d_run is not None:
                    runs[name]["methods"].update(o3d_run["methods"])
                wall[f"open3d {name}"] = time.perf_counter() - t0
    if not runs:
        sys.exit(f"error: no ground-truth pair among fragments {args.fragments}")
    wall["total"] = time.perf_counter() - t_start

    shown = {**describers, **({"open3d": _Open3DMethod()} if with_open3d else {})}
    rows = summary_rows(runs, shown)
    curve = curve_rows(runs, describers)
    print_table(rows, ["run", "method", "pairs", "FMR@0.05", "FMR@0.2", "IR", "correct", "RR", "reg pairs",
                       "RRE deg (succ.)", "RTE cm (succ.)", "ms/kp"])
    if curve:
        print()
        print_table(curve, ["run", "method", "keypoints", "FMR@0.05", "FMR@0.2", "IR", "correct", "RR"])
    print("\nwall time (s): " + ", ".join(f"{k} {v:.0f}" for k, v in wall.items()))
    (out / "results.md").write_text(markdown(rows, curve, wall, args))
    write_json(out / "results.json", {
        "scene": SCENE, "args": vars(args), "fragments": fragments, "sample_sizes": sizes,
        "fusion": {"root": str(scene_dir), "recipe": "shared/docs/3dmatch-fragments.md", "fragments": fusion},
        "keypoints": {"per_fragment": KEYPOINTS_PER_FRAGMENT, "seed": args.seed, "status": kp_status,
                      "rule": "numpy default_rng([seed, k]).choice(n, 5000, replace=False), random order; prefixes"},
        "methods": {k: d.name for k, d in shown.items()}, "paper_kitchen": PAPER_KITCHEN,
        "summary": rows, "curve": curve, "wall_s": wall, "runs": runs,
    })
    print(f"wrote {out / 'results.md'}")


if __name__ == "__main__":
    main()
