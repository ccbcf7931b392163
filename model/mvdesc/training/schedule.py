"""A run's schedule, as pure functions of the 0-based step: the epoch, the order in which an
epoch visits the training pairs (optionally weighted toward low-overlap pairs), the pair and the
seeded generator of each step and process, the learning rate's step decay (and the
:class:`LambdaLR` schedulers that follow it), the metric loss and which steps are renderer steps.

Nothing here depends on what ran before, so a run resumed at step ``s`` draws and steps exactly
as the uninterrupted run does from ``s`` on."""

from __future__ import annotations

import warnings
from typing import Collection

import numpy as np
import torch
from torch.optim.lr_scheduler import LambdaLR

from .config import TrainConfig
from .pairs import TrainingData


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


def train_weights(cfg: TrainConfig, data: TrainingData) -> np.ndarray | None:
    """The training pairs' sampling weights (:func:`pair_weights`) under ``cfg``."""
    return pair_weights([p.overlap for p in data.train], cfg.low_overlap, cfg.low_overlap_weight)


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
