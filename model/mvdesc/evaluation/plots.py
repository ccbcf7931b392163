"""The evaluation's figures from a finished run: recall curves, a strip of rendered views of
one keypoint, and one registered pair."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..inference import view_input
from ..io import read_cloud
from ..threedmatch import find_scenes
from .config import EvalConfig
from .methods import MVDescDescriber
from .report import plot_recall_curves, plot_registration, plot_views


def make_plots(results: dict, root: str | Path, describers: list, cfg: EvalConfig, out: Path) -> list[Path]:
    written = []
    path = out / "recall_curve.png"
    plot_recall_curves(results, path)
    written.append(path)
    first = next((m for m in results["methods"].values() if m["pairs"]), None)
    if first is None:
        return written
    row = first["pairs"][0]
    scene = next(s for s in find_scenes(root, cfg.gt_root, cfg.scenes) if s.name == row["scene"])
    mv = next((d for d in describers if isinstance(d, MVDescDescriber)), None)
    if mv is not None:
        k = row["i"]
        z = np.load(out / "cache" / mv.key / cfg.variant.key / scene.name / f"cloud_bin_{k}.npz")
        cloud = read_cloud(scene.fragments[k])
        vcloud, vkp, _ = cfg.variant.apply(scene.name, k, cloud, z["keypoints"])
        net = mv.model.model
        o = mv.options
        vi = view_input(vcloud, vkp[:1], voxel_size=mv.voxel_size, radius=net.cfg.default_radius if o.radius is None else o.radius,
                        knn=o.knn, sensor_origin=o.sensor_origin)
        with torch.inference_mode():
            img = net.render(*(torch.from_numpy(a) for a in (vi.points, vi.radii, vi.centres, vi.normals)),
                             dist_factor=o.dist_factor)[0].numpy()
        path = out / f"views_{scene.name}_{k}_kp{int(z['keypoints'][0])}.png"
        plot_views(img, path, f"{mv.name}: {scene.name} cloud_bin_{k}, keypoint {int(z['keypoints'][0])} "
                              f"({cfg.variant.key})")
        written.append(path)
    i, j = row["i"], row["j"]
    src = read_cloud(scene.fragments[j]).points
    tgt = read_cloud(scene.fragments[i]).points
    path = out / f"registered_{scene.name}_{i}_{j}.png"
    name = next(n for n, m in results["methods"].items() if m is first)
    plot_registration(src, tgt, np.array(row["estimate"]), path,
                      f"{name}\n{scene.name}: {j} -> {i}, rotation error {row['rotation_error_deg']:.1f} deg, "
                      f"translation error {100 * row['translation_error_m']:.1f} cm")
    written.append(path)
    return written
