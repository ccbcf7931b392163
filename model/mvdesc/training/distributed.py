"""Several processes (``torchrun``): gloo on CPU, NCCL on GPU, gradients averaged by hand.

Each process trains on its own fragment pairs; after every backward pass the gradients of all
trainable parameters (the renderer's viewpoints included) are summed over the processes in
one flat buffer and divided by their number, so every replica takes the same optimizer step
and stays identical. The same buffer carries each process's stop request (SIGINT/SIGTERM),
so all of them stop after the same step.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from ..errors import InputError


@dataclass(frozen=True)
class DistContext:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def active(self) -> bool:
        return self.world > 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup(device: str) -> DistContext:
    """Join the process group when launched by ``torchrun`` (``WORLD_SIZE`` > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "cuda":
        if not torch.cuda.is_available():
            raise InputError("device_unavailable", "device 'cuda' was requested but no CUDA GPU is available")
        torch.cuda.set_device(local)
        dev = torch.device("cuda", local)
    else:
        dev = torch.device("cpu")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return DistContext(rank, world, local, dev)


def teardown(ctx: DistContext) -> None:
    if ctx.active and dist.is_initialized():
        dist.destroy_process_group()


def barrier(ctx: DistContext) -> None:
    if ctx.active:
        dist.barrier()


def broadcast_parameters(module: torch.nn.Module, ctx: DistContext) -> None:
    """Copy rank 0's weights and buffers to every process."""
    if ctx.active:
        with torch.no_grad():
            for t in module.state_dict().values():
                dist.broadcast(t, src=0)


def average_gradients(params: list[torch.nn.Parameter], ctx: DistContext, stop: bool) -> bool:
    """Average ``params``' gradients over the processes (missing ones count as zero) and
    return whether any process asked to stop."""
    if not ctx.active:
        return stop
    dev = params[0].device if params else ctx.device
    parts = [p.grad.reshape(-1) if p.grad is not None else torch.zeros(p.numel(), device=dev) for p in params]
    flat = torch.cat(parts + [torch.tensor([1.0 if stop else 0.0], device=dev)]).float()
    dist.all_reduce(flat)
    stop_any = bool(flat[-1].item() > 0)
    flat /= ctx.world
    offset = 0
    for p in params:
        n = p.numel()
        p.grad = flat[offset:offset + n].view_as(p).to(p.dtype).clone()
        offset += n
    return stop_any


def state_digest(module: torch.nn.Module) -> bytes:
    """sha256 of a module's weights and buffers (names and raw bytes, in name order)."""
    h = hashlib.sha256()
    for name, t in sorted(module.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().view(torch.uint8).numpy().tobytes())
    return h.digest()


def replica_digests(module: torch.nn.Module, ctx: DistContext) -> list[str]:
    """Every process's digest of its own weights, hex (identical replicas: identical digests)."""
    mine = torch.frombuffer(bytearray(state_digest(module)), dtype=torch.uint8).to(ctx.device)
    if not ctx.active:
        return [bytes(mine.cpu().tolist()).hex()]
    out = [torch.zeros_like(mine) for _ in range(ctx.world)]
    dist.all_gather(out, mine)
    return [bytes(t.cpu().tolist()).hex() for t in out]
