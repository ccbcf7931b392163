"""A run's model and optimizers: a fresh seeded model or one started from a checkpoint (with the
input settings the config may change), Adam for the network and the renderer's own Adam."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Collection

import torch

from ..checkpoint import load_model
from ..config import ModelConfig
from ..errors import InputError
from ..network import MVDescModel
from .config import TrainConfig
from .step import same_input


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


def load_teacher(cfg: TrainConfig, model: MVDescModel, device) -> tuple[MVDescModel | None, str | None]:
    """The frozen teacher of ``cfg.teacher`` on ``device`` and its model id (None, None without one).
    It must take its views as the student does and give descriptors of the same length
    (``InputError("bad_config")`` otherwise): the loss compares the two on the same drawing."""
    if not cfg.teacher:
        return None, None
    loaded = load_model(cfg.teacher)
    teacher = loaded.model.to(device).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    if not same_input(model, teacher):
        raise InputError("bad_config", "the teacher takes its views otherwise than the student (renderer, voxel size, "
                                       "radius or keypoint frame): a teacher of another input cannot be compared on "
                                       "the same views")
    if teacher.cfg.net.desc_dim != model.cfg.net.desc_dim:
        raise InputError("bad_config", f"the teacher gives {teacher.cfg.net.desc_dim}-d descriptors, the student "
                                       f"{model.cfg.net.desc_dim}-d")
    return teacher, loaded.model_id


def make_optimizers(model: MVDescModel, cfg: TrainConfig) -> dict[str, torch.optim.Optimizer]:
    """Adam for the network; the renderer's own Adam (learned viewpoints only)."""
    net = [p for n, p in model.named_parameters() if not n.startswith("renderer.")]
    opts = {"net": torch.optim.Adam(net, lr=cfg.lr)}
    rend = list(model.renderer.parameters())
    if rend:
        opts["renderer"] = torch.optim.Adam(rend, lr=cfg.renderer_lr)
    return opts
