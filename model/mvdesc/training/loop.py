"""The training loop (``mvdesc train``): one readable loop and small pure helpers.

Per step and process: one fragment pair (``p_i = T p_j``), ``point_pairs`` matching points
sampled in its overlap, both fragments rendered around them (hard z-buffer forward), both
view stacks through the network, the metric loss (``cfg.loss``: the published batch-hard
triplet loss, or InfoNCE), backward, gradients averaged over
the processes, the network's Adam step. Every ``renderer_every``-th iteration (the 10th, 20th,
... by default) is also a renderer step, as in the published training code: the rendering is
differentiated (soft backward), the viewpoint range loss is added, and the renderer's own
Adam steps on that iteration's gradients clipped by value. On the other iterations the views
are rendered without a graph, so the costly soft backward is paid once per ``renderer_every``
steps.

Everything a step draws comes from generators seeded by (seed, step, rank), so a run resumed
from its saved state reproduces the uninterrupted run bit for bit.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
import warnings
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Collection

import numpy as np
import torch
import torch.nn.functional as F
from torch.optim.lr_scheduler import LambdaLR

from ..checkpoint import load_model, save_checkpoint
from ..config import ModelConfig
from ..devices import host_info
from ..errors import InputError
from ..inference import frame_radius, view_input
from ..losses import descriptor_loss, pairwise_distances, viewpoint_range_loss
from ..network import MVDescModel
from ..render.rasterize import resolve_backend
from . import distributed as D
from .augment import Augmentation, augment_fragment, draw_augmentation
from .config import TrainConfig, load_config
from .pairs import Fragment, FragmentStore, PairRecord, TrainingData, load_training_data, sample_point_pairs
from .plots import plot_curves, plot_viewpoints, read_metrics
from .runlog import RunLog, StopRequest
from .state import read_train_state, restore_train_state, save_train_state
from .validate import choose_val_pairs, validate

STATE_FILE = "state.safetensors"


# ---------------------------------------------------------------------------- pure helpers

def epoch_of(step: int, steps_per_epoch: int) -> int:
    """0-based epoch of a 0-based step."""
    return step // steps_per_epoch


def lr_at(step: int, base: float, steps_per_epoch: int, decay: float = 0.1, decay_epochs: int = 4) -> float:
    """Step decay: ``base * decay ** (epoch // decay_epochs)``."""
    return base * decay ** (epoch_of(step, steps_per_epoch) // decay_epochs)


def _stream_key(seed: int, kind: int, *rest: int, stream: int = 0) -> list[int]:
    # stream 0 keeps the keys runs have always used, so their recipes replay unchanged
    return [seed, kind, *rest] + ([stream] if stream else [])


def epoch_order(n_pairs: int, epoch: int, seed: int, stream: int = 0, weights: np.ndarray | None = None) -> np.ndarray:
    """The order in which an epoch visits the training pairs (a seeded permutation; ``stream``
    is ``TrainConfig.data_stream``). With ``weights`` (n_pairs,) > 0 it is a weighted draw
    without replacement, so an epoch shorter than the pairs (``steps_per_epoch``) visits a pair
    of weight w about w times as often as one of weight 1; None keeps the plain permutation."""
    rng = np.random.default_rng(_stream_key(seed, 1, epoch, stream=stream))
    if weights is None:
        return rng.permutation(n_pairs)
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (n_pairs,) or not np.all(weights > 0):
        raise ValueError("weights must be (n_pairs,) and positive")
    # Efraimidis-Spirakis: sorting the keys u ** (1 / w) gives the weighted draw without replacement;
    # in logs, as the keys of small weights underflow
    keys = np.log(rng.random(n_pairs)) / weights
    return np.argsort(-keys, kind="stable")


def pair_weights(overlaps: Collection[float], low_overlap: float, weight: float) -> np.ndarray | None:
    """The sampling weights of :func:`epoch_order`: ``weight`` for the pairs whose overlap is
    below ``low_overlap``, 1 for the others; None when ``weight`` is 1 (the plain order)."""
    if weight == 1.0:
        return None
    return np.where(np.asarray(list(overlaps), dtype=np.float64) < low_overlap, weight, 1.0)


def pair_index(step: int, rank: int, world: int, steps_per_epoch: int, order: np.ndarray) -> int:
    """Which training pair process ``rank`` uses at ``step``."""
    return int(order[((step % steps_per_epoch) * world + rank) % len(order)])


def step_rng(seed: int, step: int, rank: int, stream: int = 0) -> np.random.Generator:
    """The generator of everything drawn at one step on one process (point pairs,
    augmentations, rotations)."""
    return np.random.default_rng(_stream_key(seed, 2, step, rank, stream=stream))


def loss_at(step: int, cfg: TrainConfig) -> str:
    """The metric loss of 0-based ``step``: ``warmup_loss`` for the first ``warmup_steps``, then ``loss``."""
    return cfg.warmup_loss if cfg.warmup_loss and step < cfg.warmup_steps else cfg.loss


def renderer_due(step: int, every: int) -> bool:
    """Whether 0-based iteration ``step`` is a renderer step (the every-th, 2 every-th, ... iteration)."""
    return (step + 1) % every == 0


def random_rotation(rng: np.random.Generator, max_degrees: float) -> np.ndarray:
    """A rotation (3, 3) about a uniform random axis by a uniform angle in [0, max_degrees]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = math.radians(max_degrees) * rng.random()
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


# ---------------------------------------------------------------------------- one step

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
    asked; compiled with ``cfg.compile``: about 1.5x faster on CPU, same graph)."""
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


def batch_loss(model: MVDescModel, batch: Batch, cfg: TrainConfig, device,
               renderer_grad: bool = True, loss_name: str | None = None) -> tuple[torch.Tensor, dict]:
    """Loss of one batch and its parts: ``metric + range_weight * range``, the metric loss
    ``loss_name`` (default ``cfg.loss``; the published batch-hard triplet loss). With
    ``renderer_grad`` false (or fixed viewpoints) the views are rendered without a graph and
    the range loss is left out: the loss then reaches the network only."""
    renderer_grad = renderer_grad and learned_viewpoints(model)
    with torch.set_grad_enabled(renderer_grad and torch.is_grad_enabled()):
        img_i = render_views(model, batch.frag_i, batch.rows[:, 0], cfg, device, batch.aug_i)
        img_j = render_views(model, batch.frag_j, batch.rows[:, 1], cfg, device, batch.aug_j)
    desc = embed(model, torch.cat((img_i, img_j), 0), cfg, device)  # instance norm: per view, so one call is exact
    d_i, d_j = desc[:len(img_i)], desc[len(img_i):]
    metric = descriptor_loss(loss_name or cfg.loss, d_i, d_j, cfg.margin, cfg.temperature)
    range_loss = viewpoint_range_loss(model.renderer) if renderer_grad else metric.new_zeros(())
    loss = metric + cfg.range_weight * range_loss
    with torch.no_grad():
        dist = pairwise_distances(d_i, d_j)
        pos = dist.diagonal()
        neg = dist.masked_fill(torch.eye(len(pos), dtype=torch.bool, device=dist.device), float("inf")).min(1).values
    stats = {"loss": float(loss.detach()), "metric": float(metric.detach()), "range": float(range_loss.detach()),
             "pos_dist": float(pos.mean()), "neg_dist": float(neg.mean()), "batch_acc": float((pos < neg).float().mean())}
    return loss, stats


# ---------------------------------------------------------------------------- model, optimizers

def build_model(cfg: TrainConfig, init: str | Path | None,
                given: Collection[str] | None = None) -> tuple[MVDescModel, TrainConfig, dict]:
    """A fresh model (seeded) or the model of ``init`` (our checkpoint or published weights).

    With ``init`` the model is the checkpoint's, except the input settings and the number of
    in-plane rotations that ``cfg`` sets: those named in ``given`` (the dotted keys the user wrote,
    :func:`~mvdesc.training.config.given_keys`), or, when ``given`` is None, those that differ
    from the defaults."""
    if init is None:
        torch.manual_seed(cfg.seed)
        return MVDescModel(cfg.model), cfg, {}
    loaded = load_model(init)
    ck, default = loaded.model.cfg, ModelConfig()

    def weights_shape(net_cfg):  # the in-plane rotations share the CNN's weights: not part of their shape
        return replace(net_cfg, num_rotations=default.net.num_rotations)

    if (cfg.model.render, weights_shape(cfg.model.net)) not in ((default.render, default.net),
                                                                (ck.render, weights_shape(ck.net))):
        raise InputError("bad_config", "with --init the model settings come from the checkpoint: drop the model.render.* "
                                       "and model.net.* settings (the input: model.voxel_size, default_radius, "
                                       "dist_factor, frame and frame_radius, and model.net.num_rotations, may be set)")
    # a written model.render.* / model.net.* value the checkpoint does not have cannot apply: say so
    # (without given, a value equal to the default cannot be told from an unset one)
    mine, theirs = cfg.model.to_dict(), ck.to_dict()
    for key in sorted(given or ()):
        if not key.startswith(("model.render.", "model.net.")) or key == "model.net.num_rotations":
            continue
        part, _, name = key.removeprefix("model.").partition(".")
        if name in mine[part] and mine[part][name] != theirs[part][name]:
            raise InputError("bad_config", f"{key}={mine[part][name]!r}: the checkpoint has {theirs[part][name]!r}, "
                                           "and with --init the model settings come from it (the input's and "
                                           "model.net.num_rotations may be set)")
    # the input: what the config sets, else the checkpoint's (fine-tuning to a new input sampling or
    # frame, or to fewer in-plane rotations: the same weights on fewer rotated copies of each view)
    def wanted(key: str, value, default_value) -> bool:  # does cfg set this one?
        return value != default_value if given is None else key in given

    scale = {k: getattr(cfg.model if wanted(f"model.{k}", getattr(cfg.model, k), getattr(default, k)) else ck, k)
             for k in ("default_radius", "dist_factor", "voxel_size", "frame", "frame_radius")}
    rotations = (cfg.model.net if wanted("model.net.num_rotations", cfg.model.net.num_rotations,
                                         default.net.num_rotations) else ck.net).num_rotations
    model_cfg = replace(ck, **scale, net=replace(ck.net, num_rotations=rotations))
    torch.manual_seed(cfg.seed)
    model = loaded.model
    if model_cfg != ck:
        model = MVDescModel(model_cfg)
        model.load_state_dict(loaded.model.state_dict())
    return model.train(), replace(cfg, model=model_cfg), {"path": str(init), "model": loaded.model_id,
                                                          "meta": loaded.meta}


def make_optimizers(model: MVDescModel, cfg: TrainConfig) -> dict[str, torch.optim.Optimizer]:
    """Adam for the network; the renderer's own Adam (learned viewpoints only)."""
    net = [p for n, p in model.named_parameters() if not n.startswith("renderer.")]
    opts = {"net": torch.optim.Adam(net, lr=cfg.lr)}
    rend = list(model.renderer.parameters())
    if rend:
        opts["renderer"] = torch.optim.Adam(rend, lr=cfg.renderer_lr)
    return opts


def viewpoints(model: MVDescModel) -> dict:
    rho, phi, theta = (t.detach().cpu().tolist() for t in model.renderer.clamped_viewpoints())
    return {"rho": rho, "phi": phi, "theta": theta}


def hardware(ctx: D.DistContext) -> dict:
    """What a checkpoint records of the machine: the host, the device and the processes."""
    out = {**host_info(), "device": str(ctx.device), "processes": ctx.world}
    if ctx.device.type == "cuda":
        out["gpu"] = torch.cuda.get_device_name(ctx.device)
    return out


# ---------------------------------------------------------------------------- run bookkeeping

def checkpoint_meta(cfg: TrainConfig, data: TrainingData, step: int, steps_per_epoch: int, elapsed: float,
                    ctx: D.DistContext, metrics: dict, init: dict) -> dict:
    return {
        "source": "mvdesc train", "trained_on": f"{data.root} (scenes: {', '.join(data.train_scenes[:20])}"
                                                f"{' ...' if len(data.train_scenes) > 20 else ''})",
        "data": data.summary(), "steps": step, "epochs": round(step / steps_per_epoch, 3),
        "point_pairs_seen": step * cfg.point_pairs * ctx.world, "train_time_s": round(elapsed, 1),
        "hardware": hardware(ctx), "config": cfg.to_dict(), "metrics": metrics, "init": init,
    }


def run_config(out: str | Path, config: str | Path | None, overrides: list[str], *, resume: bool = False) -> TrainConfig:
    """The configuration of a run in ``out``: defaults <- ``config`` file <- ``overrides``; when
    resuming, the saved run's configuration instead of the defaults, whose model settings must
    stay as they were (``InputError("bad_config")``; a longer schedule is fine)."""
    if not resume:
        return load_config(config, overrides)
    saved, _ = read_train_state(Path(out) / STATE_FILE)
    cfg = load_config(config, overrides, base=saved["config"])
    if cfg.model.to_dict() != TrainConfig.from_dict(saved["config"]).model.to_dict():
        raise InputError("bad_config", "the model settings of a resumed run cannot change")
    return cfg


def make_schedulers(opts: dict[str, torch.optim.Optimizer], cfg: TrainConfig, steps_per_epoch: int,
                    step: int) -> list[LambdaLR]:
    """One :class:`LambdaLR` per optimizer on :func:`lr_at`'s step decay of its base rate
    (``cfg.lr``, ``cfg.renderer_lr``), set to the rate of 0-based ``step``. The position is
    recomputed from the step rather than restored, so a resumed run (whatever its saved
    optimizer groups hold) continues with exactly the rates of the uninterrupted one."""
    def factor(s: int) -> float:  # 1.0 * decay ** k: the same float as lr_at(s, base) / base would be
        return lr_at(s, 1.0, steps_per_epoch, cfg.lr_decay, cfg.lr_decay_epochs)

    schedulers = []
    for name, opt in opts.items():
        for g in opt.param_groups:
            g["initial_lr"] = cfg.lr if name == "net" else cfg.renderer_lr
        schedulers.append(LambdaLR(opt, factor, last_epoch=step - 1))
    return schedulers


def advance(schedulers: list[LambdaLR]) -> None:
    """Every scheduler to the next step. The renderer's optimizer steps only every
    ``renderer_every``-th iteration while its rate follows the step count: torch's warning
    about a scheduler stepping before its optimizer does not apply."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Detected call of `lr_scheduler.step\(\)` before `optimizer.step\(\)`")
        for sched in schedulers:
            sched.step()


@dataclass
class Run:
    """What stays fixed while a run trains: its folder, settings, data, processes, model and
    optimizers, schedule and log."""

    out: Path
    cfg: TrainConfig
    data: TrainingData
    ctx: D.DistContext
    model: MVDescModel
    opts: dict[str, torch.optim.Optimizer]
    init_info: dict
    steps_per_epoch: int
    total: int
    runlog: RunLog


@dataclass
class Progress:
    """What a run has done: steps taken, training seconds, the last validation, recent losses."""

    step: int = 0
    elapsed: float = 0.0
    last_val: dict = field(default_factory=dict)
    recent: list[float] = field(default_factory=list)

    def recent_loss(self) -> float | None:
        """Mean of the last 50 training losses (None before the first step)."""
        return float(np.mean(self.recent[-50:])) if self.recent else None


def save_run(run: Run, progress: Progress, tag: str | None) -> None:
    """Checkpoint ``checkpoints/<tag>.safetensors`` (when tagged) and ``last.safetensors``, the
    training state and the plots. Rank 0 writes; all ranks hold the same weights."""
    if not run.ctx.main:
        return
    cfg, data, step = run.cfg, run.data, progress.step
    metrics = dict(progress.last_val, train_loss_recent=progress.recent_loss())
    meta = checkpoint_meta(cfg, data, step, run.steps_per_epoch, progress.elapsed, run.ctx, metrics, run.init_info)
    ckpt_dir = run.out / "checkpoints"
    if tag:
        save_checkpoint(run.model, ckpt_dir / f"{tag}.safetensors", meta)
    save_checkpoint(run.model, ckpt_dir / "last.safetensors", meta)
    order = epoch_order(len(data.train), epoch_of(min(step, run.total - 1), run.steps_per_epoch), cfg.seed,
                        cfg.data_stream, train_weights(cfg, data))
    info = {"step": step, "elapsed_s": progress.elapsed, "world": run.ctx.world, "config": cfg.to_dict(),
            "data_digest": data.digest(), "data": data.summary(), "init": run.init_info, "last_val": progress.last_val,
            "steps_per_epoch": run.steps_per_epoch, "total_steps": run.total, "recent_losses": progress.recent[-50:]}
    save_train_state(run.out / STATE_FILE, run.model, run.opts, info, torch.from_numpy(order))
    if cfg.plots:
        rows = read_metrics(run.runlog.path)
        plot_curves(rows, run.out / "curves.png")
        plot_viewpoints([r for r in rows if r.get("kind") == "train" and "viewpoints" in r][::max(1, step // 200)]
                        + [{"step": step, "viewpoints": viewpoints(run.model)}], run.out / "viewpoints.png")


def train_weights(cfg: TrainConfig, data: TrainingData) -> np.ndarray | None:
    """The training pairs' sampling weights (:func:`pair_weights`) under ``cfg``."""
    return pair_weights([p.overlap for p in data.train], cfg.low_overlap, cfg.low_overlap_weight)


def low_val_pairs(val: list[PairRecord], chosen: list[PairRecord], cfg: TrainConfig) -> list[PairRecord]:
    """``cfg.val_low_pairs`` validation pairs below ``cfg.low_overlap`` overlap, none of ``chosen``
    (seeded, as :func:`choose_val_pairs`)."""
    if not cfg.val_low_pairs:
        return []
    taken = {p.name for p in chosen}
    pool = [p for p in val if p.overlap < cfg.low_overlap and p.name not in taken]
    return choose_val_pairs(pool, cfg.val_low_pairs, cfg.seed)


def run_validation(run: Run, progress: Progress, store: FragmentStore, val_pairs: list[PairRecord],
                   val_low: list[PairRecord], step: int, epoch: int) -> None:
    """:func:`validate` on ``val_pairs`` (``val_*``) and on ``val_low`` (``val_low_*``) on rank 0,
    kept as ``progress.last_val`` and logged; every rank then waits for it."""
    if run.ctx.main:
        cfg, device = run.cfg, run.ctx.device
        out = validate(run.model, run.data, store, val_pairs, cfg, device) if val_pairs else {}
        if val_low:
            low = validate(run.model, run.data, store, val_low, cfg, device)
            out.update({"val_low_" + k[len("val_"):]: v for k, v in low.items()})
        progress.last_val = out
        run.model.train()
        run.runlog.write({"kind": "val", "step": step, "epoch": epoch, **out})
    D.barrier(run.ctx)


# ---------------------------------------------------------------------------- the loop

def train(data_root: str | Path, out: str | Path, cfg: TrainConfig, *, init: str | Path | None = None,
          resume: bool = False, should_stop: Callable[[int], bool] | None = None,
          given: Collection[str] | None = None) -> dict:
    """Train on the scenes under ``data_root``; everything goes to ``out``. Returns a summary.

    ``resume``: continue from ``out/state.safetensors`` (``cfg`` must be that run's config,
    possibly with a longer schedule: :func:`run_config`). ``given``: the settings the user wrote,
    for ``init`` (:func:`build_model`). ``should_stop(step)``: asked after
    every step (tests, callers); SIGINT/SIGTERM do the same. A stop saves a checkpoint and the state.
    """
    out = Path(out)
    ctx = D.setup(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    state_path = out / STATE_FILE
    saved = read_train_state(state_path) if resume else None
    if not resume and state_path.exists():
        raise InputError("run_exists", f"{out} already holds a training state: resume it (--resume) or choose another --out")
    if saved is not None:
        init_info = saved[0].get("init", {})
        model = MVDescModel(cfg.model)
    else:
        model, cfg, init_info = build_model(cfg, init, given)
    model.to(ctx.device).train()
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = out / "cache"
    if ctx.main:  # one process fills the cache, the others then read it
        data = load_training_data(data_root, cfg, cache_dir)
    D.barrier(ctx)
    if not ctx.main:
        data = load_training_data(data_root, cfg, cache_dir)
    store = FragmentStore(cache_dir, cfg.knn, whole_normals=cfg.model.voxel_size == 0)
    steps_per_epoch = cfg.steps_per_epoch or max(1, len(data.train) // ctx.world)
    total = cfg.max_steps or cfg.epochs * steps_per_epoch
    opts = make_optimizers(model, cfg)
    progress = Progress()
    if saved is not None:
        info, tensors = saved
        if info["data_digest"] != data.digest():
            raise InputError("data_changed", f"the training pairs under {data_root} differ from the saved run's "
                                             f"({info['data_digest']} vs {data.digest()})")
        if info["world"] != ctx.world:
            raise InputError("bad_config", f"the run was saved with {info['world']} processes, resumed with {ctx.world}")
        restore_train_state(info, tensors, model, opts)
        model.to(ctx.device)
        progress = Progress(info["step"], info["elapsed_s"], info.get("last_val", {}), list(info.get("recent_losses", [])))
    else:
        D.broadcast_parameters(model, ctx)
    schedulers = make_schedulers(opts, cfg, steps_per_epoch, progress.step)
    val_pairs = choose_val_pairs(data.val, cfg.val_pairs, cfg.seed)
    val_low = low_val_pairs(data.val, val_pairs, cfg)
    weights = train_weights(cfg, data)
    runlog = RunLog(out, ctx.main, cfg.tensorboard, progress.step if saved is not None else None)
    run = Run(out, cfg, data, ctx, model, opts, init_info, steps_per_epoch, total, runlog)
    if ctx.main:
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    stop = StopRequest()
    net_params = list(opts["net"].param_groups[0]["params"])
    rend_params = list(opts["renderer"].param_groups[0]["params"]) if "renderer" in opts else []
    interrupted = False
    bar = None
    if cfg.progress and ctx.main:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, initial=progress.step, unit="step", dynamic_ncols=True, desc="train")
    try:
        if cfg.val_at_start and saved is None and progress.step == 0 and (val_pairs or val_low):
            run_validation(run, progress, store, val_pairs, val_low, 0, 0)
        while progress.step < total:
            step = progress.step
            t0 = time.perf_counter()
            epoch = epoch_of(step, steps_per_epoch)
            order = epoch_order(len(data.train), epoch, cfg.seed, cfg.data_stream, weights)
            pair = data.train[pair_index(step, ctx.rank, ctx.world, steps_per_epoch, order)]
            batch = make_batch(data, store, pair, cfg, step_rng(cfg.seed, step, ctx.rank, cfg.data_stream))
            t1 = time.perf_counter()
            with_renderer = "renderer" in opts and renderer_due(step, cfg.renderer_every)
            for opt in opts.values():
                opt.zero_grad(set_to_none=True)
            loss_name = loss_at(step, cfg)
            loss, stats = batch_loss(model, batch, cfg, ctx.device, renderer_grad=with_renderer, loss_name=loss_name)
            loss.backward()
            want_stop = stop.requested or bool(should_stop and should_stop(step + 1))
            want_stop = D.average_gradients(net_params + (rend_params if with_renderer else []), ctx, want_stop)
            opts["net"].step()
            if with_renderer:
                if cfg.renderer_clip > 0:
                    torch.nn.utils.clip_grad_value_(rend_params, cfg.renderer_clip)
                opts["renderer"].step()
            step = progress.step = step + 1
            dt = time.perf_counter() - t0
            progress.elapsed += dt
            progress.recent.append(stats["loss"])
            if step % cfg.log_every == 0 or step == total:
                runlog.write({"kind": "train", "step": step, "epoch": epoch, **stats, "renderer_step": with_renderer,
                              "loss_name": loss_name,
                              "lr": opts["net"].param_groups[0]["lr"], "step_s": round(dt, 4),
                              "data_s": round(t1 - t0, 4), "pairs_per_s": round(cfg.point_pairs * ctx.world / dt, 3),
                              "elapsed_s": round(progress.elapsed, 2), "pair": pair.name, "viewpoints": viewpoints(model)})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{np.mean(progress.recent[-20:]):.3f}",
                                pairs_s=f"{cfg.point_pairs * ctx.world / dt:.1f}", epoch=epoch)
            epoch_end = step % steps_per_epoch == 0
            due_val = (step % cfg.val_every == 0) if cfg.val_every else epoch_end
            if (val_pairs or val_low) and (due_val or step == total) and not want_stop:
                run_validation(run, progress, store, val_pairs, val_low, step, epoch)
            if want_stop:
                interrupted = True
                save_run(run, progress, f"step_{step:07d}")
                break
            if epoch_end or step == total:
                save_run(run, progress, f"epoch_{epoch + 1:03d}" if epoch_end else f"step_{step:07d}")
            elif cfg.checkpoint_every and step % cfg.checkpoint_every == 0:
                save_run(run, progress, f"step_{step:07d}")
            advance(schedulers)  # after logging and saving: both record the rate this step used
        digests = D.replica_digests(model, ctx)
    finally:
        stop.close()
        runlog.close()
        if bar is not None:
            bar.close()
    summary = {"step": progress.step, "total_steps": total, "steps_per_epoch": steps_per_epoch,
               "interrupted": interrupted, "elapsed_s": round(progress.elapsed, 2),
               "train_loss_recent": progress.recent_loss(), "validation": progress.last_val,
               "replica_digests": digests, "processes": ctx.world,
               "checkpoint": str(out / "checkpoints" / "last.safetensors"), "data": data.summary()}
    if ctx.main:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    D.teardown(ctx)
    return summary
