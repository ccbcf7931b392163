"""A reconstruction's outputs, each written atomically: the trajectory (the 3DMatch / Redwood
``.log`` layout), the edges and the run's summary (JSON), the merged cloud (PLY) and a top-down
picture (PNG)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_write, write_text
from ..threedmatch import read_gt_log, write_gt_log
from .store import jsonable

TRAJECTORY = "trajectory.log"
EDGES = "edges.json"
SUMMARY = "reconstruction.json"
MERGED = "merged.ply"
TOPDOWN = "topdown.png"


def write_trajectory(path: str | Path, poses: dict[int, np.ndarray], num_fragments: int) -> Path:
    """One block per placed fragment k: ``k k n`` (n the number of fragments) and the 4x4 pose
    that moves fragment k into fragment 0's frame (:func:`~mvdesc.threedmatch.write_gt_log`)."""
    return atomic_write(path, lambda tmp: write_gt_log(tmp, {(k, k): p for k, p in poses.items()}, num_fragments))


def read_trajectory(path: str | Path) -> dict[int, np.ndarray]:
    """``{k: 4x4 pose of fragment k in fragment 0's frame}`` of a :func:`write_trajectory` file."""
    return {i: t for (i, _), t in read_gt_log(path).items()}


def write_json(path: str | Path, value) -> Path:
    return write_text(path, json.dumps(jsonable(value), indent=1, sort_keys=True) + "\n")


def merged_cloud(clouds: dict[int, np.ndarray], poses: dict[int, np.ndarray], voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The placed fragments' points (each (N, 3), its own frame) moved into fragment 0's frame and
    merged on a ``voxel``-metre grid (Open3D's voxel down-sampling; colours mean the fragments'
    colours, one per fragment). Returns points (M, 3) and colours (M, 3) in [0, 1]."""
    from matplotlib import colormaps

    from .._open3d import open3d, point_cloud

    o3d = open3d()
    cmap = colormaps["tab20"]
    pcd = o3d.geometry.PointCloud()
    for k in sorted(poses):
        part = point_cloud(clouds[k])
        part.transform(poses[k])
        part.paint_uniform_color(list(cmap(k % 20)[:3]))
        pcd += part
    if voxel > 0:
        pcd = pcd.voxel_down_sample(voxel)
    return np.asarray(pcd.points), np.asarray(pcd.colors)


def write_merged(path: str | Path, points: np.ndarray, colors: np.ndarray) -> Path:
    """The merged cloud as a binary PLY (Open3D's writer)."""
    from .._open3d import open3d, point_cloud

    o3d = open3d()
    pcd = point_cloud(points)
    pcd.colors = o3d.utility.Vector3dVector(np.asarray(colors, dtype=np.float64))

    def write(tmp: Path) -> None:
        if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
            raise OSError(f"{tmp}: Open3D could not write the merged cloud")

    return atomic_write(path, write)


def write_topdown(path: str | Path, points: np.ndarray, colors: np.ndarray, poses: dict[int, np.ndarray], title: str,
                  max_points: int = 60000, seed: int = 0) -> Path:
    """A top-down (x-z) picture of the merged cloud, each fragment's origin marked with its index."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    idx = rng.choice(len(points), size=min(max_points, len(points)), replace=False) if len(points) else np.zeros(0, int)
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.scatter(points[idx, 0], points[idx, 2], s=0.8, c=colors[idx], linewidths=0)
    for k, p in sorted(poses.items()):
        ax.plot(p[0, 3], p[2, 3], "k^", ms=4)
        ax.annotate(str(k), (p[0, 3], p[2, 3]), fontsize=7, xytext=(2, 2), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title, fontsize=8)
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=120, format="png")

    try:
        return atomic_write(path, write)
    finally:
        plt.close(fig)
