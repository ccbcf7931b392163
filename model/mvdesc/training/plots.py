"""Training plots (matplotlib, PNG): loss and validation curves, and the learned viewpoints
(as the paper's supplementary figure: camera positions around a keypoint on its local frame's
upper hemisphere, from their initial to their current place)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_metrics(path: str | Path) -> list[dict]:
    p = Path(path)
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def plot_curves(rows: list[dict], out: str | Path) -> Path:
    """Training loss (raw and a moving average) and validation metrics against the step."""
    plt = _pyplot()
    train = [r for r in rows if r.get("kind") == "train"]
    val = [r for r in rows if r.get("kind") == "val"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    if train:
        steps = np.array([r["step"] for r in train])
        loss = np.array([r["loss"] for r in train])
        ax.plot(steps, loss, lw=0.6, alpha=0.4, label="loss")
        k = max(1, min(50, len(loss) // 10))
        smooth = np.convolve(loss, np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1:], smooth, lw=1.5, label=f"mean of {k}")
        # the metric-loss part ("triplet" in runs logged before it was renamed)
        metric = [r.get("metric", r.get("triplet")) for r in train]
        if all(v is not None for v in metric):
            names = sorted({r.get("loss_name", "batch_hard") for r in train})
            ax.plot(steps, metric, lw=0.6, alpha=0.5, label="metric loss (" + ", ".join(names) + ")")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title("training loss")
    ax.legend(loc="upper right")
    ax = axes[1]
    for key, label in (("val_fmr_0.05", "FMR tau2=0.05"), ("val_fmr_0.2", "FMR tau2=0.2"),
                       ("val_inlier_ratio", "inlier ratio"), ("val_registration", "registration"),
                       ("val_low_inlier_ratio", "inlier ratio, low overlap"),
                       ("val_low_registration", "registration, low overlap")):
        pts = [(r["step"], r[key]) for r in val if key in r]
        if pts:  # the low-overlap set dashed, in the colour of its all-overlap line
            ax.plot(*zip(*pts), marker="o", label=label, ls="--" if "_low_" in key else "-",
                    color={"val_low_inlier_ratio": "C2", "val_low_registration": "C3"}.get(key))
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("step")
    ax.set_title("validation (held-out scenes)")
    if val:
        ax.legend(loc="lower right")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def eye_positions(rho, phi, theta) -> np.ndarray:
    """(V, 3) camera positions in the keypoint's local frame (z = normal), metres."""
    rho, phi, theta = (np.asarray(v, dtype=np.float64) for v in (rho, phi, theta))
    return np.stack((rho * np.sin(phi) * np.cos(theta), rho * np.sin(phi) * np.sin(theta), rho * np.cos(phi)), 1)


def plot_viewpoints(history: list[dict], out: str | Path) -> Path:
    """``history``: rows with ``step`` and ``viewpoints`` {rho, phi, theta} (clamped values).
    Left: 3D positions on the hemisphere, paths from the first row to the last. Right: top
    view (x, y) with the distance as colour."""
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    u, v = np.meshgrid(np.linspace(0, 2 * math.pi, 25), np.linspace(0, math.pi / 2, 8))
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.85", lw=0.5)
    ax.scatter([0], [0], [0], color="k", s=30)
    ax.quiver(0, 0, 0, 0, 0, 0.3, color="k", lw=1)
    paths = np.stack([eye_positions(**r["viewpoints"]) for r in history]) if history else np.zeros((0, 0, 3))
    colours = plt.cm.tab10(np.arange(paths.shape[1]) % 10) if len(paths) else []
    for k in range(paths.shape[1] if len(paths) else 0):
        ax.plot(paths[:, k, 0], paths[:, k, 1], paths[:, k, 2], color=colours[k], lw=1)
        ax.scatter(*paths[0, k], color=colours[k], marker="x", s=25)
        ax.scatter(*paths[-1, k], color=colours[k], marker="o", s=40)
    ax.set_box_aspect((1, 1, 0.5))
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(0, 1)
    step = history[-1]["step"] if history else 0
    ax.set_title(f"viewpoints (x: initial, o: step {step})")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.add_patch(plt.Circle((0, 0), 1.0, fill=False, color="0.7"))
    ax2.add_patch(plt.Circle((0, 0), 0.3, fill=False, color="0.85", ls="--"))
    if len(paths):
        sc = ax2.scatter(paths[-1, :, 0], paths[-1, :, 1], c=np.linalg.norm(paths[-1], axis=1), cmap="viridis",
                         vmin=0.3, vmax=1.0, s=60, zorder=3)
        for k in range(paths.shape[1]):
            ax2.plot(paths[:, k, 0], paths[:, k, 1], color=colours[k], lw=1)
            ax2.annotate(str(k), paths[-1, k, :2], textcoords="offset points", xytext=(4, 4))
        fig.colorbar(sc, ax=ax2, label="distance rho (m)")
    ax2.set_aspect("equal")
    ax2.set_xlim(-1.1, 1.1)
    ax2.set_ylim(-1.1, 1.1)
    ax2.set_title("top view (along the normal)")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
