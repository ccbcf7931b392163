"""Descriptors under evaluation, behind one small interface (``Describer``).

* :class:`MVDescDescriber` -- a checkpoint through :func:`mvdesc.inference.describe`.
* :func:`lmvcnn_describer` -- the LMVCNN rule through the core's configuration: 3 k-medoid
  hemisphere directions x 3 distances (9 views) and max pooling, with the CNN and embedding
  weights of the given checkpoint (an untrained rule swap, not a retrained LMVCNN).
* :class:`FPFHDescriber` -- Open3D FPFH on the same keypoints.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Protocol, Sequence

import numpy as np

from ..baselines import fpfh
from ..checkpoint import LoadedModel, state_sha256
from ..inference import DescribeOptions, DescribeStats, describe, frame_radius
from ..network import MVDescModel
from ..ops.normals import with_normals
from ..pointcloud import PointCloud
from .layout import Profile


class Describer(Protocol):
    name: str  # shown in tables
    key: str  # names the descriptor cache: changes whenever the output would

    def describe(self, cloud: PointCloud, keypoints: np.ndarray, stats: DescribeStats) -> np.ndarray: ...


@dataclass
class MVDescDescriber:
    """A checkpoint through :func:`~mvdesc.inference.describe` with ``options``."""

    model: LoadedModel
    options: DescribeOptions = DescribeOptions()
    name: str = ""

    def __post_init__(self) -> None:
        self.name = self.name or f"mvdesc ({self.model.model_id})"

    @property
    def voxel_size(self) -> float:
        """The canonical sampling the descriptors are computed at (metres; 0: none)."""
        return self.options.resolved_voxel_size(self.model.model.cfg)

    @property
    def key(self) -> str:
        o = self.options
        path = "exact" if o.exact else f"{o.engine}-{self.precision}"
        voxel = f"-v{self.voxel_size:g}" if self.voxel_size else ""  # unsampled keys as before: their caches stay valid
        fr = frame_radius(self.model.model.cfg, o.frame, o.frame_radius)
        frame = f"-local{fr:g}" if fr is not None else ""  # likewise the up frame's
        return f"{self.model.model_id}-{path}-r{o.radius}-d{o.dist_factor}{voxel}{frame}"

    @property
    def precision(self) -> str:
        """The precision the descriptors are computed in: the options', with ``auto`` resolved on
        this machine (int8 or fp32 by the CPU, :func:`~mvdesc.engines.selection.auto_precision`),
        so that a descriptor cache never serves one precision's descriptors for the other's."""
        if self.options.precision != "auto" or self.options.exact:
            return self.options.precision
        from ..devices import resolve_device
        from ..engines.selection import resolve_for

        return resolve_for(self.model.model, self.options.engine, "auto", resolve_device(self.options.device))[1]

    def describe(self, cloud, keypoints, stats):
        return describe(cloud, keypoints, self.model, self.options, progress=len(keypoints) >= 1000, stats=stats)


def lmvcnn_describer(source: LoadedModel, options: DescribeOptions = DescribeOptions()) -> MVDescDescriber:
    """LMVCNN's viewpoint rule and max pooling with ``source``'s CNN and embedding weights."""
    cfg = source.model.cfg
    cfg = replace(cfg, render=replace(cfg.render, viewpoints="clustered", num_views=9),
                  net=replace(cfg.net, fusion="max"))
    model = MVDescModel(cfg)
    state = source.model.state_dict()
    missing, unexpected = model.load_state_dict(
        {k: v for k, v in state.items() if k.startswith(("cnn.", "embed."))}, strict=False)
    if unexpected or any(not k.startswith("renderer.") for k in missing):
        raise ValueError(f"cannot build the LMVCNN rule from this checkpoint (missing {missing}, unexpected {unexpected})")
    model.eval()
    sd = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    loaded = LoadedModel(model, state_sha256(sd), {"source": f"LMVCNN rule with {source.model_id}'s CNN/embedding"})
    return MVDescDescriber(loaded, options, name=f"LMVCNN rule ({source.model_id} CNN)")


@dataclass
class FPFHDescriber:
    voxel: float = 0.025
    radius: float = 0.125
    max_nn: int = 100
    name: str = "FPFH (Open3D)"

    @property
    def key(self) -> str:
        return f"fpfh-surface-v{self.voxel:g}-r{self.radius:g}-n{self.max_nn}"

    def describe(self, cloud, keypoints, stats):
        t = time.perf_counter()
        cloud = with_normals(cloud)  # FPFH needs every point's normal (the search surface's too)
        out = fpfh(cloud, keypoints, voxel=self.voxel, radius=self.radius, max_nn=self.max_nn)
        stats.network_s += time.perf_counter() - t
        stats.keypoints = len(keypoints)
        return out



def needs_model(baselines: Sequence[str], with_model: bool = True) -> bool:
    """Whether an evaluation loads a checkpoint: to evaluate it (``with_model``), or for the
    LMVCNN rule, which borrows its CNN and embedding."""
    return with_model or "lmvcnn" in baselines


def make_describers(model: LoadedModel | None, baselines: Sequence[str], options: DescribeOptions, profile: Profile,
                    with_model: bool = True) -> list[Describer]:
    """The methods an evaluation compares, in table order: ``model`` (unless ``with_model`` is
    false), then the LMVCNN rule and FPFH when ``baselines`` name them (``"lmvcnn"``, ``"fpfh"``),
    all at ``profile``'s scale. ``model`` must be given when :func:`needs_model` says so."""
    describers: list[Describer] = []
    if with_model:
        describers.append(MVDescDescriber(model, options))
    if "lmvcnn" in baselines:
        describers.append(lmvcnn_describer(model, options))
    if "fpfh" in baselines:
        describers.append(FPFHDescriber(voxel=profile.fpfh_voxel, radius=profile.fpfh_radius))
    return describers
