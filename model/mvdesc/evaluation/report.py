"""Reports from ``results.json``: a Markdown table in the paper's layout and PNG plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import metrics as M


def _pct(v) -> str:
    return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{100 * v:.1f}"


def _num(v, digits=1) -> str:
    return "–" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.{digits}f}"


def markdown(results: dict) -> str:
    """Tables with scenes as rows and methods as columns (as in the paper), one per metric,
    then a summary row per method and the running time per keypoint."""
    methods = list(results["methods"])
    scenes = sorted({s for m in results["methods"].values() for s in m["scenes"]})
    cfg = results["config"]
    lines = [f"# Evaluation: {results['benchmark']} ({cfg['variant']})", "",
             f"Root `{results['root']}`; keypoints per fragment: {cfg['keypoints'] or 'all in file / 5000 sampled'}; "
             f"tau1 = {cfg['tau1']} m; {cfg['fmr_rule']}; RANSAC {cfg['ransac_iterations']} iterations, "
             f"seed {cfg['ransac_seed']}.", ""]
    tables = [("Feature-match recall, tau2 = 0.05 (%)", "fmr_0.05", _pct),
              ("Feature-match recall, tau2 = 0.2 (%)", "fmr_0.2", _pct),
              ("Inlier ratio (%)", "inlier_ratio", _pct),
              ("Correct correspondences (mean per pair)", "correct", _num),
              ("Registration recall, non-consecutive pairs with gt.info (%)", "registration_recall", _pct),
              ("Registration success, all pairs (%)", "success_all_pairs", _pct)]
    for title, key, fmt in tables:
        lines += [f"## {title}", "", "| scene | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
        for s in scenes:
            row = [fmt(results["methods"][m]["scenes"].get(s, {}).get(key)) for m in methods]
            lines.append(f"| {s} | " + " | ".join(row) + " |")
        lines.append("| **average** | " + " | ".join(fmt(results["methods"][m]["average"][key]) for m in methods) + " |")
        lines.append("")
    lines += ["## Summary", "",
              "| method | pairs | FMR@0.05 | FMR@0.2 | IR | correct | mutual matches | RR | success (all) | ms/kp prepare | ms/kp render | ms/kp network |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        a, t = results["methods"][m]["average"], results["methods"][m]["ms_per_keypoint"]
        lines.append(f"| {m} | {a['pairs']} | {_pct(a['fmr_0.05'])} | {_pct(a['fmr_0.2'])} | {_pct(a['inlier_ratio'])} | "
                     f"{_num(a['correct'])} | {_num(a['matches'])} | {_pct(a['registration_recall'])} | "
                     f"{_pct(a['success_all_pairs'])} | {_num(t['prepare'])} | {_num(t['render'])} | {_num(t['network'])} |")
    rules = sorted({r for m in results["methods"].values() for s in m["scenes"].values() for r in s["success_rules"]})
    lines += ["", f"Registration success rule(s) used: {', '.join(rules)} (gt.info: eps <= 0.04; rre_rte: rotation "
              f"< {M.RRE_MAX_DEG:g} deg and translation < {M.RTE_MAX_M:g} m, used where gt.info is missing). "
              "Prepare = reading, variant and normals; render and network as timed by describe()."]
    if results.get("skipped_pairs"):
        n = sum(len(v) for v in results["skipped_pairs"].values())
        lines += ["", f"Skipped {n} ground-truth pairs whose fragments are not present."]
    return "\n".join(lines) + "\n"


def plot_recall_curves(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for name, m in results["methods"].items():
        ax.plot(M.CURVE_TAU2, [100 * v for v in m["average"]["curve"]], marker="o", ms=3, label=name)
    ax.set_xlabel("inlier ratio threshold tau2")
    ax.set_ylabel("feature-match recall (%)")
    ax.set_title(f"{results['benchmark']} ({results['config']['variant']}), tau1 = {results['config']['tau1']} m")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_views(images: np.ndarray, path: Path, title: str) -> None:
    """A strip of rendered depth views (V, S, S), metres; 0 = empty."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = images.shape[0]
    fig, axes = plt.subplots(1, v, figsize=(1.6 * v, 2.0))
    hit = images[images > 0]
    lo, hi = (float(hit.min()), float(hit.max())) if hit.size else (0.0, 1.0)
    for k, ax in enumerate(np.atleast_1d(axes)):
        shown = np.ma.masked_where(images[k] <= 0, images[k])
        ax.imshow(shown, cmap="viridis_r", vmin=lo, vmax=hi)
        ax.set_title(f"view {k}", fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_registration(source: np.ndarray, target: np.ndarray, transform: np.ndarray, path: Path, title: str,
                      max_points: int = 20000, seed: int = 0) -> None:
    """Top-down (x-z) scatter of the target and the transformed source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)

    def sub(p):
        return p[rng.choice(len(p), size=min(max_points, len(p)), replace=False)]

    moved = sub(source).astype(np.float64) @ transform[:3, :3].T + transform[:3, 3]
    tgt = sub(target)
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(tgt[:, 0], tgt[:, 2], s=0.2, c="0.5", label="target")
    ax.scatter(moved[:, 0], moved[:, 2], s=0.2, c="tab:orange", alpha=0.5, label="source (registered)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title, fontsize=8)
    ax.legend(markerscale=20, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
