"""One training step's work: the batch (a fragment pair, point pairs sampled in its overlap,
each fragment's augmentation), the views rendered around the points through the inference
path's own input function, the network's descriptors and the loss.

On a renderer step the rendering is differentiated (soft backward) and the viewpoint range loss
is added; on the other steps the views are rendered without a graph, so the loss reaches the
network only and the costly soft backward is paid once per ``renderer_every`` steps."""

from __future__ import annotations

import contextlib
import math
import warnings
import weakref
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from ..inference import frame_radius, view_input
from ..losses import descriptor_loss, distill_loss, pairwise_distances, viewpoint_range_loss
from ..network import MVDescModel
from ..render.rasterize import resolve_backend
from .augment import Augmentation, augment_fragment, draw_augmentation
from .config import TrainConfig
from .pairs import Fragment, FragmentStore, PairRecord, TrainingData, sample_point_pairs


def random_rotation(rng: np.random.Generator, max_degrees: float) -> np.ndarray:
    """A rotation (3, 3) about a uniform random axis by a uniform angle in [0, max_degrees]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = math.radians(max_degrees) * rng.random()
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


@dataclass
class Batch:
    """One step's input: fragments i and j, (B, 2) point pairs (index in i, index in j) and
    each fragment's augmentation (:mod:`.augment`; ``rotate_degrees`` turns j as well)."""

    pair: PairRecord
    frag_i: Fragment
    frag_j: Fragment
    rows: np.ndarray
    aug_i: Augmentation = field(default_factory=Augmentation.identity)
    aug_j: Augmentation = field(default_factory=Augmentation.identity)


def make_batch(data: TrainingData, store: FragmentStore, pair: PairRecord, cfg: TrainConfig,
               rng: np.random.Generator) -> Batch:
    fi = store.get(pair.scene, data.fragment_path(pair.scene, pair.i))
    fj = store.get(pair.scene, data.fragment_path(pair.scene, pair.j))
    rows = sample_point_pairs(pair.candidates, fi.points, cfg.point_pairs, cfg.min_separation, rng)
    aug_i, aug_j = Augmentation.identity(), Augmentation.identity()
    if cfg.rotate_degrees > 0:
        aug_j = Augmentation(random_rotation(rng, cfg.rotate_degrees))
    settings = cfg.augment
    if settings.active:  # drawn only when asked for: runs without augmentation draw exactly what they did
        aug_i = draw_augmentation(rng, settings)
        extra = draw_augmentation(rng, settings)
        aug_j = replace(extra, rotation=extra.rotation @ aug_j.rotation)
    return Batch(pair, fi, fj, rows, aug_i, aug_j)


def render_views(model: MVDescModel, frag: Fragment, idx: np.ndarray, cfg: TrainConfig, device,
                 aug: Augmentation | None = None) -> torch.Tensor:
    """Depth images (B, V, S, S) around points ``idx`` (B,) of ``frag`` after its augmentation
    ``aug``, drawn through the inference path's own input function
    (:func:`~mvdesc.inference.view_input`: the model's canonical sampling, normals, radii and
    keypoint frame, as :func:`~mvdesc.inference.describe` draws them). The
    renderer's backward-only crop (:attr:`MultiViewRenderer.soft_crop_radius`) follows
    ``cfg.crop_radius`` (0: off, the whole cloud feeds the gradient, as published)."""
    model.renderer.soft_crop_radius = cfg.crop_radius if cfg.crop_radius > 0 else None
    cloud, kp = augment_fragment(frag.points, frag.normals, idx, aug or Augmentation.identity())
    vi = view_input(cloud, kp, voxel_size=cfg.model.voxel_size, radius=cfg.radius or cfg.model.default_radius, knn=cfg.knn,
                    frame_radius=frame_radius(cfg.model))
    pts, rad, ctr, nrm = (torch.from_numpy(a).to(device) for a in (vi.points, vi.radii, vi.centres, vi.normals))
    ups = None if vi.ups is None else torch.from_numpy(vi.ups).to(device)
    # the culled forward where the compiled CPU renderer draws: describe()'s images, bit for bit,
    # for a fraction of the work (the backward is the soft one over the whole cloud either way)
    index = model.renderer.cloud_index(pts, rad) if resolve_backend(cfg.backend, pts.device) == "numba" else None
    return model.render(pts, rad, ctr, nrm, backend=cfg.backend, ups=ups, index=index)


def autocast(cfg: TrainConfig, device):
    if cfg.precision == "bf16":
        return torch.autocast(torch.device(device).type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


_compiled: "weakref.WeakKeyDictionary[MVDescModel, Callable | None]" = weakref.WeakKeyDictionary()


def network_fn(model: MVDescModel, compile_network: bool) -> Callable[[torch.Tensor], torch.Tensor]:
    """``model.embed_views``, or its ``torch.compile`` version (built once per model; None in
    the cache marks a compiler that failed here, and the eager network is used, with a warning)."""
    if not compile_network:
        return model.embed_views
    if model not in _compiled:
        _compiled[model] = torch.compile(model.embed_views, dynamic=False)
    return _compiled[model] or model.embed_views


def embed(model: MVDescModel, images: torch.Tensor, cfg: TrainConfig, device) -> torch.Tensor:
    """(B, V, S, S) views -> (B, D) float32 unit descriptors (network under bf16 autocast when
    asked; compiled with ``cfg.compile``: the same graph)."""
    fn = network_fn(model, cfg.compile)
    with autocast(cfg, device):
        try:
            desc = fn(images)
        except Exception as exc:  # noqa: BLE001 - a missing C++ compiler etc.: train on, eagerly
            if fn is model.embed_views:
                raise
            warnings.warn(f"torch.compile failed ({type(exc).__name__}: {exc}); training the eager network",
                          RuntimeWarning, stacklevel=2)
            _compiled[model] = None
            desc = model.embed_views(images)
    return F.normalize(desc.float(), dim=1)


def learned_viewpoints(model: MVDescModel) -> bool:
    return model.cfg.render.viewpoints == "learned"


def same_input(student: MVDescModel, teacher: MVDescModel) -> bool:
    """Whether ``teacher`` takes its views as ``student`` does (renderer settings, canonical sampling,
    radii and keypoint frame), so that one drawing serves both where their viewpoints agree."""
    a, b = student.cfg, teacher.cfg
    return ((a.render, a.voxel_size, a.default_radius, a.frame) == (b.render, b.voxel_size, b.default_radius, b.frame)
            and frame_radius(a) == frame_radius(b))


def same_viewpoints(student: MVDescModel, teacher: MVDescModel) -> bool:
    return all(torch.equal(x.detach().cpu(), y.detach().cpu())
               for x, y in zip(student.renderer.clamped_viewpoints(), teacher.renderer.clamped_viewpoints()))


def teacher_descriptors(teacher: MVDescModel, student: MVDescModel, batch: Batch, images: torch.Tensor,
                        cfg: TrainConfig, device) -> torch.Tensor:
    """The teacher's (2B, D) unit descriptors of the batch's points, fp32, without a graph: on the
    student's ``images`` (2B, V, S, S) while both have the same viewpoints, else on views drawn by
    the teacher's renderer (:func:`same_input` holds: the trainer checks it when it loads the teacher)."""
    with torch.no_grad():
        if not same_viewpoints(student, teacher):
            images = torch.cat((render_views(teacher, batch.frag_i, batch.rows[:, 0], cfg, device, batch.aug_i),
                                render_views(teacher, batch.frag_j, batch.rows[:, 1], cfg, device, batch.aug_j)), 0)
        return F.normalize(teacher.embed_views(images).float(), dim=1)


def batch_loss(model: MVDescModel, batch: Batch, cfg: TrainConfig, device,
               renderer_grad: bool = True, loss_name: str | None = None,
               teacher: MVDescModel | None = None) -> tuple[torch.Tensor, dict]:
    """Loss of one batch and its parts: ``metric + range_weight * range`` (+ ``teacher_weight *
    distill`` with a ``teacher``), the metric loss ``loss_name`` (default ``cfg.loss``; the published
    batch-hard triplet loss). With ``renderer_grad`` false (or fixed viewpoints) the views are
    rendered without a graph and the range loss is left out: the loss then reaches the network only."""
    renderer_grad = renderer_grad and learned_viewpoints(model)
    with torch.set_grad_enabled(renderer_grad and torch.is_grad_enabled()):
        img_i = render_views(model, batch.frag_i, batch.rows[:, 0], cfg, device, batch.aug_i)
        img_j = render_views(model, batch.frag_j, batch.rows[:, 1], cfg, device, batch.aug_j)
    images = torch.cat((img_i, img_j), 0)
    desc = embed(model, images, cfg, device)  # instance norm: per view, so one call is exact
    d_i, d_j = desc[:len(img_i)], desc[len(img_i):]
    metric = descriptor_loss(loss_name or cfg.loss, d_i, d_j, cfg.margin, cfg.temperature)
    range_loss = viewpoint_range_loss(model.renderer) if renderer_grad else metric.new_zeros(())
    loss = metric + cfg.range_weight * range_loss
    extra = {}
    if teacher is not None and cfg.teacher_weight > 0:
        target = teacher_descriptors(teacher, model, batch, images, cfg, device)
        distil, parts = distill_loss(desc, target, cfg.teacher_temperature, cfg.teacher_relational)
        loss = loss + cfg.teacher_weight * distil
        extra = {"distill": parts["loss"], "teacher_cos": parts["cos"], "teacher_top1": parts["top1"]}
    with torch.no_grad():
        dist = pairwise_distances(d_i, d_j)
        pos = dist.diagonal()
        neg = dist.masked_fill(torch.eye(len(pos), dtype=torch.bool, device=dist.device), float("inf")).min(1).values
    stats = {"loss": float(loss.detach()), "metric": float(metric.detach()), "range": float(range_loss.detach()),
             "pos_dist": float(pos.mean()), "neg_dist": float(neg.mean()), "batch_acc": float((pos < neg).float().mean()),
             **extra}
    return loss, stats
