"""The training loop (``mvdesc train``): one readable loop, the run's configuration and its saving.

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

Beside it: the schedule (:mod:`.schedule`: pair order, step generators, learning rate, loss,
renderer steps), one step's work (:mod:`.step`: batch, views, descriptors, loss) and the model
set-up (:mod:`.setup`: model and optimizers). Their names used by callers (``build_model``,
``make_optimizers``, ``Batch``, ``make_batch``, ``render_views``, ``embed``, ...) stay importable
from here.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Collection

import numpy as np
import torch

from .. import _numba
from ..checkpoint import save_checkpoint
from ..devices import host_info
from ..errors import InputError
from ..network import MVDescModel
from . import distributed as D
from .config import TrainConfig, load_config
from .pairs import FragmentStore, PairRecord, TrainingData, load_training_data, sample_point_pairs  # noqa: F401 - re-exported
from .plots import plot_curves, plot_viewpoints, read_metrics
from .runlog import RunLog, StopRequest
from .schedule import (
    advance,
    epoch_of,
    epoch_order,
    loss_at,
    make_schedulers,
    pair_index,
    renderer_due,
    step_rng,
    train_weights,
)
from .setup import build_model, load_teacher, make_optimizers
from .state import read_train_state, restore_train_state, save_train_state
from .step import Batch, batch_loss, embed, make_batch, render_views  # noqa: F401 - re-exported
from .validate import choose_val_pairs, validate

STATE_FILE = "state.safetensors"


def viewpoints(model: MVDescModel) -> dict:
    """The renderer's viewpoints (lists ``rho``, ``phi``, ``theta``), as the log and the plots record them."""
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
                    ctx: D.DistContext, metrics: dict, init: dict, teacher: str | None = None) -> dict:
    meta = {
        "source": "mvdesc train", "trained_on": f"{data.root} (scenes: {', '.join(data.train_scenes[:20])}"
                                                f"{' ...' if len(data.train_scenes) > 20 else ''})",
        "data": data.summary(), "steps": step, "epochs": round(step / steps_per_epoch, 3),
        "point_pairs_seen": step * cfg.point_pairs * ctx.world, "train_time_s": round(elapsed, 1),
        "hardware": hardware(ctx), "config": cfg.to_dict(), "metrics": metrics, "init": init,
    }
    if teacher:  # the model id the descriptors were also pulled toward (the bundling rule checks its lineage)
        meta["teacher"] = teacher
    return meta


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
    teacher_id: str | None = None  # the model id of cfg.teacher (recorded in every checkpoint)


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
    meta = checkpoint_meta(cfg, data, step, run.steps_per_epoch, progress.elapsed, run.ctx, metrics, run.init_info,
                           run.teacher_id)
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
        _numba.launch_threads()  # first: starting its OpenMP pool resets torch's threads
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
    teacher, teacher_id = load_teacher(cfg, model, ctx.device)
    run = Run(out, cfg, data, ctx, model, opts, init_info, steps_per_epoch, total, runlog, teacher_id)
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
            loss, stats = batch_loss(model, batch, cfg, ctx.device, renderer_grad=with_renderer, loss_name=loss_name,
                                     teacher=teacher)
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
