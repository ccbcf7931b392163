"""The resumable training state: one safetensors file, no pickle.

Tensors: ``model.<name>`` (weights and buffers), ``opt.<optimizer>.<param index>.<name>``
(Adam's moments and step counts), ``rng.torch`` / ``rng.cuda`` (generator states) and
``order`` (the current epoch's pair order). Header metadata ``state``: JSON with the step, elapsed time, the training config,
the optimizers' param groups and non-tensor entries, the data digest and the recent losses.
The file is written to a temporary name and renamed, so an interrupted save leaves the
previous state intact. ``state.json`` beside it is a human-readable copy of the header.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from ..errors import InputError
from ..io.atomic import atomic_write, write_text

FORMAT = "mvdesc-train-state"
VERSION = 1


def optimizer_to_flat(name: str, opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer's state dict as (tensors, JSON-able rest)."""
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in sd["state"].items():
        for key, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"opt.{name}.{idx}.{key}"] = value.detach().cpu().clone().contiguous()
            else:
                scalars.setdefault(str(idx), {})[key] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def optimizer_from_flat(name: str, opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], rest: dict[str, Any]) -> None:
    state: dict[int, dict[str, Any]] = {}
    prefix = f"opt.{name}."
    for key, value in tensors.items():
        if key.startswith(prefix):
            idx, field = key[len(prefix):].split(".", 1)
            state.setdefault(int(idx), {})[field] = value
    for idx, entry in rest["scalars"].items():
        state.setdefault(int(idx), {}).update(entry)
    groups = []
    for g in rest["param_groups"]:
        g = dict(g)
        if "betas" in g:
            g["betas"] = tuple(g["betas"])
        groups.append(g)
    opt.load_state_dict({"state": state, "param_groups": groups})


def save_train_state(path: str | Path, model: torch.nn.Module, optimizers: dict[str, torch.optim.Optimizer],
                     info: dict[str, Any], order: torch.Tensor) -> None:
    """Write the full training state (see the module docstring) atomically."""
    path = Path(path)
    tensors = {f"model.{k}": v.detach().cpu().clone().contiguous() for k, v in model.state_dict().items()}
    opt_info = {}
    for name, opt in optimizers.items():
        t, rest = optimizer_to_flat(name, opt)
        tensors.update(t)
        opt_info[name] = rest
    tensors["rng.torch"] = torch.get_rng_state()
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        tensors["rng.cuda"] = torch.cuda.get_rng_state()
    tensors["order"] = order.to(torch.int64).cpu().contiguous()
    header = dict(info, optimizers=opt_info)
    text = json.dumps(header)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: save_file(tensors, str(tmp), metadata={"format": FORMAT, "version": str(VERSION),
                                                                            "state": text}))
    write_text(path.with_suffix(".json"), json.dumps(header, indent=2) + "\n")


def read_train_state(path: str | Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """(header info, tensors) of a saved training state."""
    path = Path(path)
    if not path.is_file():
        raise InputError("state_not_found", f"{path}: no training state to resume from")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = dict(f.metadata() or {})
        tensors = load_file(str(path), device="cpu")
    except Exception as exc:
        raise InputError("state_unreadable", f"{path}: not a readable training state ({exc})") from None
    if meta.get("format") != FORMAT or int(meta.get("version", "0")) > VERSION:
        raise InputError("state_unreadable", f"{path}: not an mvdesc training state (format {meta.get('format')!r})")
    return json.loads(meta["state"]), tensors


def restore_train_state(info: dict[str, Any], tensors: dict[str, torch.Tensor], model: torch.nn.Module,
                        optimizers: dict[str, torch.optim.Optimizer]) -> None:
    """Load weights, optimizer states and RNG states into ``model`` and ``optimizers``."""
    weights = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
    model.load_state_dict(weights, strict=True)
    for name, opt in optimizers.items():
        optimizer_from_flat(name, opt, tensors, info["optimizers"][name])
    torch.set_rng_state(tensors["rng.torch"])
    if "rng.cuda" in tensors and torch.cuda.is_available():
        torch.cuda.set_rng_state(tensors["rng.cuda"])
