"""Distillation (``mvdesc distill``): a narrower student network trained to give a teacher's descriptors.

The student shares the teacher's renderer (its viewpoints copied and frozen), input and fusion;
only its CNN widths (``widths``) and the in-plane rotations it pools over (``rotations``) may
differ. Its data: keypoints drawn among the canonical samples of the training fragments (a share
of the fragments turned by a uniform random rotation first), their view stacks drawn once through
the library's own describe stages (:func:`~mvdesc.inference.view_input`,
:func:`~mvdesc.inference.stages.compiled_stages`) and the teacher's descriptors of them computed
once by its inference engine (what ``describe`` gives), the stacks kept as float16. Each step: a batch of stacks through the student,
loss = mean(1 - cos(student, teacher)) + ``relational_weight`` * KL(teacher || student) of the
softmax over the batch's teacher descriptors of the similarities / ``temperature`` (so that each
student descriptor's nearest teacher descriptors stay the teacher's own), AdamW, a linear warm-up
then a cosine learning rate. Validation (:func:`~mvdesc.training.validate.validate`) on the held-out
scenes' pairs the trainer uses; every validation writes a checkpoint, the best validation inlier
ratio is ``checkpoints/best.safetensors``. A stop (SIGINT/SIGTERM, ``time_limit_min``) validates and
saves the step it stopped at.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Callable, get_type_hints

import numpy as np
import torch

from .. import _numba
from ..checkpoint import load_model, save_checkpoint
from ..config import ModelConfig
from ..devices import host_info
from ..engines import network_engine
from ..engines.cache import numpy_state
from ..errors import InputError
from ..inference import DescribeOptions, frame_radius, view_input
from ..inference.options import DescribeStats
from ..inference.stages import compiled_stages
from ..io import read_cloud
from ..io.atomic import save_npz
from ..losses import distill_loss
from ..model_file import part_sha256
from ..network import MVDescModel, rot90_images
from ..ops.sampling import voxel_centroids
from ..pointcloud import PointCloud
from ..threedmatch import discover_scenes
from .augment import uniform_rotation
from .config import TrainConfig, _coerce, apply_overrides
from .pairs import FragmentStore, TrainingData, scene_pairs, split_scenes
from .plots import plot_curves, read_metrics
from .runlog import RunLog, StopRequest
from .validate import choose_val_pairs, validate

SEED31_ROOMS = tuple(f"synth-s31-{k:04d}" for k in range(8))


@dataclass(frozen=True)
class DistillConfig:
    """Everything that decides a distillation run (the data, teacher and run folder are arguments)."""

    widths: tuple[int, ...] = (16, 16, 32, 32, 64, 64)  # the student's CNN widths
    rotations: int = 0  # the in-plane rotations of each view the student pools over (0: the teacher's)
    turn_stacks: bool = False  # each training stack turned in-plane by a random one of the teacher's rotations
    init: str = "slice"  # "slice": each tensor the teacher's leading channels; "random"
    keypoints_per_fragment: int = 300
    rotate_share: float = 0.5  # share of the fragments turned by a uniform random rotation before drawing
    max_fragments: int = 0  # 0: every training fragment
    batch: int = 256
    steps: int = 6000
    lr: float = 2e-3
    warmup_steps: int = 100
    weight_decay: float = 1e-4
    temperature: float = 0.05
    relational_weight: float = 1.0
    seed: int = 0
    threads: int = 2
    time_limit_min: float = 0.0  # stop training after this many minutes (0: none)
    log_every: int = 10
    val_every: int = 500
    val_at_start: bool = True  # validate the initial student (step 0) too
    teacher_val: bool = True  # validate the teacher on the same pairs after training
    # validation as the trainer's synth-cpu runs: seed 0, pairs from 10 % overlap, 16 pairs, 250 keypoints
    val_scenes: tuple[str, ...] = SEED31_ROOMS
    val_seed: int = 0
    min_overlap: float = 0.1
    val_pairs: int = 16
    val_keypoints: int = 250
    val_ransac_iterations: int = 10_000
    plots: bool = True

    def __post_init__(self) -> None:
        checks = [
            (self.init in ("slice", "random"), "init must be slice or random"),
            (self.rotations in (0, 1, 2, 4), "rotations must be 0 (the teacher's), 1, 2 or 4"),
            (self.keypoints_per_fragment >= 1 and self.max_fragments >= 0, "keypoints_per_fragment >= 1, max_fragments >= 0"),
            (0 <= self.rotate_share <= 1, "rotate_share must be in [0, 1]"),
            (self.batch >= 2 and self.steps >= 1, "batch >= 2 and steps >= 1"),
            (self.lr > 0 and self.warmup_steps >= 0 and self.weight_decay >= 0, "lr > 0, warmup_steps >= 0, weight_decay >= 0"),
            (self.temperature > 0 and self.relational_weight >= 0, "temperature > 0, relational_weight >= 0"),
            (self.threads >= 0 and self.time_limit_min >= 0, "threads >= 0, time_limit_min >= 0"),
            (self.log_every >= 1 and self.val_every >= 0, "log_every >= 1, val_every >= 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise InputError("bad_config", message)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_overrides(cls, overrides: list[str]) -> "DistillConfig":
        """Defaults <- ``key=value`` overrides (as ``mvdesc train``'s: JSON values, lists as ``[..]`` or ``a,b``)."""
        d = apply_overrides(cls().to_dict(), overrides)
        hints, known = get_type_hints(cls), {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError("bad_config", f"unknown distillation setting(s) {unknown}; known: {sorted(known)}")
        return cls(**{k: _coerce(k, v, hints[k]) for k, v in d.items()})

    def validation(self, model: ModelConfig) -> TrainConfig:
        """The trainer's configuration :func:`validate` and the pair cache read."""
        return TrainConfig(model=model, seed=self.val_seed, min_overlap=self.min_overlap, val_scenes=self.val_scenes,
                           val_pairs=self.val_pairs, val_keypoints=self.val_keypoints,
                           val_ransac_iterations=self.val_ransac_iterations)


# ---------------------------------------------------------------------------- the student

def make_student(teacher: MVDescModel, cfg: DistillConfig) -> MVDescModel:
    """The teacher's model with ``cfg.widths`` CNN widths and ``cfg.rotations`` in-plane rotations
    (the teacher's where 0): the renderer the teacher's (frozen); with ``init`` slice every other
    tensor the teacher's leading entries along each axis (every tensor's shape is independent of the
    rotations: soft-view pooling weighs any number of views)."""
    rotations = cfg.rotations or teacher.cfg.net.num_rotations
    try:
        student_cfg = replace(teacher.cfg, net=replace(teacher.cfg.net, widths=tuple(cfg.widths), num_rotations=rotations))
    except ValueError as exc:
        raise InputError("bad_config", f"widths or rotations: {exc}") from None
    torch.manual_seed(cfg.seed)
    student = MVDescModel(student_cfg)
    teacher_state = teacher.state_dict()
    state = student.state_dict()
    for name, t in state.items():
        if name.startswith("renderer.") or cfg.init == "slice":
            t.copy_(teacher_state[name][tuple(slice(0, n) for n in t.shape)])
    for p in student.renderer.parameters():
        p.requires_grad_(False)
    return student


# ---------------------------------------------------------------------------- the data

@dataclass
class Stacks:
    """The training set: ``images`` (N, V, S, S) float16 depth images, ``targets`` (N, D) float32
    teacher descriptors, ``fragments`` the fragments they were drawn from."""

    images: torch.Tensor
    targets: torch.Tensor
    fragments: list[str]


def teacher_stacks(cloud: PointCloud, keypoints: np.ndarray, teacher: MVDescModel, engine) -> tuple[np.ndarray, np.ndarray]:
    """View stacks (K, V, S, S) float32 of ``keypoints`` of ``cloud`` and the teacher's descriptors
    (K, D) float32 of them, through describe's own stages and options (the default path)."""
    cfg, opts = teacher.cfg, DescribeOptions()
    vi = view_input(cloud, keypoints, voxel_size=opts.resolved_voxel_size(cfg), radius=cfg.default_radius, knn=opts.knn,
                    sensor_origin=opts.sensor_origin, frame_radius=frame_radius(cfg))
    render, embed = compiled_stages(vi, cfg, teacher, None, cfg.dist_factor, opts.batch_size, engine, DescribeStats())
    images, descs = [], []
    for a in range(0, len(keypoints), opts.batch_size):
        images.append(render(a))
        descs.append(embed(images[-1]))
    return np.concatenate(images), np.concatenate(descs)


def build_stacks(fragments: list[tuple[str, Path]], teacher: MVDescModel, cfg: DistillConfig, cache: Path | None,
                 say: Callable[[str], None] = print) -> Stacks:
    """:func:`teacher_stacks` of ``cfg.keypoints_per_fragment`` keypoints among the canonical
    samples of each fragment ``(scene, path)`` (a ``rotate_share`` of them turned first), each
    fragment's draw seeded by ``cfg.seed`` and its name; kept per fragment in ``cache``, keyed by
    the file, the teacher and the settings."""
    if cfg.max_fragments:
        fragments = fragments[:cfg.max_fragments]
    teacher_digest = _digest(teacher)
    engine = None
    voxel = DescribeOptions().resolved_voxel_size(teacher.cfg)
    images, targets = [], []
    t0 = time.perf_counter()
    for n, (scene, path) in enumerate(fragments):
        name = f"{scene}/{path.name}"
        key = {"fragment": f"{name}:{path.stat().st_size}:{path.stat().st_mtime_ns}", "teacher": teacher_digest,
               "keypoints": cfg.keypoints_per_fragment, "rotate_share": cfg.rotate_share, "seed": cfg.seed}
        digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
        entry = None if cache is None else cache / "stacks" / scene / f"{path.stem}-{digest}.npz"
        if entry is not None and entry.is_file():
            with np.load(entry) as z:
                images.append(z["images"])
                targets.append(z["targets"])
            continue
        if engine is None:
            engine = network_engine(teacher, "auto", "fp32", "cpu")
        rng = np.random.default_rng([cfg.seed, 29, int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)])
        points = read_cloud(path).points.astype(np.float64)
        if rng.random() < cfg.rotate_share:
            points = points @ uniform_rotation(rng).T
        canonical = voxel_centroids(points, voxel) if voxel > 0 else points
        count = min(cfg.keypoints_per_fragment, len(canonical))
        kp = np.sort(rng.choice(len(canonical), size=count, replace=False))
        im, de = teacher_stacks(PointCloud(np.asarray(canonical, dtype=np.float32)), kp, teacher, engine)
        images.append(im.astype(np.float16))
        targets.append(de.astype(np.float32))
        if entry is not None:
            entry.parent.mkdir(parents=True, exist_ok=True)
            save_npz(entry, images=images[-1], targets=targets[-1])
        if (n + 1) % 10 == 0 or n + 1 == len(fragments):
            say(f"stacks: {n + 1} / {len(fragments)} fragments, {sum(map(len, targets))} keypoints, {time.perf_counter() - t0:.0f} s")
    return Stacks(torch.from_numpy(np.concatenate(images)), torch.from_numpy(np.concatenate(targets)),
                  [f"{s}/{p.name}" for s, p in fragments])


def _digest(model: MVDescModel) -> str:
    """The model's tensors, renderer and network, by the inference caches' digest (:func:`~mvdesc.model_file.part_sha256`)."""
    state = numpy_state(model)
    return f"{part_sha256(state, renderer=True)[:16]}-{part_sha256(state, renderer=False)[:16]}"


# ---------------------------------------------------------------------------- one step

def turned_stacks(images: torch.Tensor, rotations: int, generator: torch.Generator) -> torch.Tensor:
    """(B, V, S, S) view stacks, each turned in-plane (all its views alike) by a random one of the
    ``rotations`` turns a teacher pools over (multiples of 360 / ``rotations`` degrees). Soft-view
    pooling is blind to the order of its views, and the teacher pools each view's turns, so its
    descriptor of a turned stack is its descriptor of the stack: the same target, and a student that
    pools over fewer turns learns the teacher's indifference to them."""
    step = 4 // rotations
    k = torch.randint(0, rotations, (len(images),), generator=generator) * step
    out = images.clone()
    for q in range(step, 4, step):
        sel = k == q
        if bool(sel.any()):
            out[sel] = rot90_images(images[sel], q)
    return out


def learning_rate(step: int, cfg: DistillConfig) -> float:
    """Linear warm-up over ``warmup_steps``, then cosine from ``lr`` to ``lr / 100`` at ``steps``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, t))))


# ---------------------------------------------------------------------------- the loop

def distill(data_root: str | Path, out: str | Path, cfg: DistillConfig, teacher_path: str | Path | None = None,
            should_stop: Callable[[int], bool] | None = None, say: Callable[[str], None] = print) -> dict:
    """Distil the teacher (a checkpoint or published weights; None: the default) into a student of
    ``cfg.widths`` on the training scenes under ``data_root``; everything goes to ``out``. Returns a summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        _numba.launch_threads()  # first: starting its OpenMP pool resets torch's threads
        torch.set_num_threads(cfg.threads)
    loaded = load_model(teacher_path)
    teacher = loaded.model.eval()
    student = make_student(teacher, cfg)
    vcfg = cfg.validation(student.cfg)
    data = validation_data(data_root, vcfg, out / "cache")
    store = FragmentStore(out / "cache", vcfg.knn, whole_normals=student.cfg.voxel_size == 0)
    val_pairs = choose_val_pairs(data.val, vcfg.val_pairs, vcfg.seed)
    fragments = [(s, p) for s in data.train_scenes for _, p in sorted(data.scenes[s].fragments.items())]
    stacks = build_stacks(fragments, teacher, cfg, out / "cache", say)
    say(f"{len(stacks.targets)} keypoints of {len(stacks.fragments)} fragments")
    (out / "config.json").write_text(json.dumps({"distill": cfg.to_dict(), "model": student.cfg.to_dict()}, indent=2) + "\n")
    runlog = RunLog(out, True, False, None)
    n = len(stacks.targets)
    opt = torch.optim.AdamW([p for p in student.parameters() if p.requires_grad], lr=cfg.lr, weight_decay=cfg.weight_decay)
    best: dict = {}
    last_val: dict = {}
    teacher_val: dict = {}

    def run_val(step: int) -> None:
        nonlocal best, last_val
        if not val_pairs:
            return
        student.eval()
        last_val = validate(student, data, store, val_pairs, vcfg, "cpu")
        student.train()
        runlog.write({"kind": "val", "step": step, **last_val})
        meta = checkpoint_meta(loaded.model_id, data, stacks, cfg, step, elapsed, last_val, recent)
        save_checkpoint(student, out / "checkpoints" / f"step_{step:07d}.safetensors", meta)
        if not best or last_val["val_inlier_ratio"] > best["val_inlier_ratio"]:
            best = dict(last_val, step=step)
            save_checkpoint(student, out / "checkpoints" / "best.safetensors", dict(meta, chosen="best validation inlier ratio"))
        say(f"step {step}: validation {json.dumps({k: round(v, 4) for k, v in last_val.items()})}")
        if cfg.plots:
            plot_curves(read_metrics(runlog.path), out / "curves.png")

    stop = StopRequest()
    elapsed, recent, step, interrupted = 0.0, [], 0, False
    student.train()
    if cfg.val_at_start:
        run_val(0)
    try:
        order = np.random.default_rng([cfg.seed, 31, 0]).permutation(n)
        cursor, epoch = 0, 0
        while step < cfg.steps:
            t0 = time.perf_counter()
            if cursor + cfg.batch > n:
                epoch, cursor = epoch + 1, 0
                order = np.random.default_rng([cfg.seed, 31, epoch]).permutation(n)
            idx = torch.from_numpy(order[cursor:cursor + cfg.batch])
            cursor += cfg.batch
            lr = learning_rate(step, cfg)
            for group in opt.param_groups:
                group["lr"] = lr
            images = stacks.images[idx].float()
            if cfg.turn_stacks and teacher.cfg.net.num_rotations > 1:
                images = turned_stacks(images, teacher.cfg.net.num_rotations, torch.Generator().manual_seed(cfg.seed * 1_000_003 + step))
            loss, stats = distill_loss(student.embed_views(images), stacks.targets[idx], cfg.temperature, cfg.relational_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            dt = time.perf_counter() - t0
            elapsed += dt
            recent = (recent + [stats["loss"]])[-50:]
            if step % cfg.log_every == 0 or step == cfg.steps:
                runlog.write({"kind": "train", "step": step, "epoch": epoch, **stats, "lr": lr, "step_s": round(dt, 4),
                              "elapsed_s": round(elapsed, 1)})
            over_time = bool(cfg.time_limit_min and elapsed > 60 * cfg.time_limit_min)
            want_stop = stop.requested or over_time or bool(should_stop and should_stop(step))
            if want_stop or step == cfg.steps or (cfg.val_every and step % cfg.val_every == 0):
                run_val(step)
            if want_stop:
                interrupted = True
                break
        if val_pairs and cfg.teacher_val:  # the teacher's own figures on the same pairs, the bar the student is measured against
            teacher_val = validate(teacher, data, store, val_pairs, vcfg, "cpu")
            runlog.write({"kind": "teacher_val", "step": step, **teacher_val})
            say(f"teacher validation {json.dumps({k: round(v, 4) for k, v in teacher_val.items()})}")
    finally:
        stop.close()
        runlog.close()
    meta = checkpoint_meta(loaded.model_id, data, stacks, cfg, step, elapsed, last_val, recent)
    save_checkpoint(student, out / "checkpoints" / "last.safetensors", meta)
    summary = {"step": step, "steps": cfg.steps, "interrupted": interrupted, "elapsed_s": round(elapsed, 1),
               "train_loss_recent": float(np.mean(recent)) if recent else None, "keypoints": n, "validation": last_val,
               "best": best, "teacher_validation": teacher_val, "checkpoint": str(out / "checkpoints" / ("best.safetensors" if best else "last.safetensors"))}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def validation_data(root: str | Path, vcfg: TrainConfig, cache: Path) -> TrainingData:
    """The scenes under ``root`` split as the trainer splits them, with the validation scenes'
    pairs (:func:`~mvdesc.training.pairs.scene_pairs`); the training pairs are not needed here."""
    scenes = {s.name: s for s in discover_scenes(root)}
    train_names, val_names = split_scenes(list(scenes), vcfg)
    val = [r for n in val_names for r in scene_pairs(scenes[n], vcfg, cache)]
    return TrainingData(Path(root), scenes, [], val, train_names, val_names)


def checkpoint_meta(teacher_id: str, data, stacks: Stacks, cfg: DistillConfig, step: int, elapsed: float,
                    metrics: dict, recent: list[float]) -> dict:
    """What a student's checkpoint records: its teacher, data, recipe, schedule and validation."""
    scenes = sorted({f.split("/")[0] for f in stacks.fragments})
    return {
        "source": "mvdesc distill", "teacher": teacher_id,
        "trained_on": (f"distilled from {teacher_id}: its descriptors of {len(stacks.targets)} keypoints "
                       f"({cfg.keypoints_per_fragment} per fragment among the canonical samples, {cfg.rotate_share:.0%} of the "
                       f"fragments turned at random) of {len(stacks.fragments)} fragments of {len(scenes)} simulated rooms under "
                       f"{data.root} ({', '.join(scenes)}); loss 1 - cos + {cfg.relational_weight} x relational KL "
                       f"(temperature {cfg.temperature}); {step} steps of {cfg.batch}; validated on {', '.join(data.val_scenes)}"),
        "steps": step, "train_time_s": round(elapsed, 1), "keypoints": len(stacks.targets),
        "train_loss_recent": float(np.mean(recent)) if recent else None, "config": cfg.to_dict(),
        "metrics": metrics, "hardware": host_info(),
    }
