"""The torch engine: the model itself, eager, fp32 or bf16 autocast, on any device (the
reference), and the rule that runs a shared model without modifying it."""

from __future__ import annotations

import contextlib
import copy
from typing import TYPE_CHECKING

import numpy as np

from .memory import cached

if TYPE_CHECKING:  # torch is imported where a torch model is used, never for a ModelFile
    import torch
    from torch import nn


def _mode_matters(net: nn.Module) -> bool:
    """Whether ``net.training`` can change the network's output (batch norm, dropout,
    instance norm with running statistics). The MVDesc network has none of these."""
    from torch import nn

    mode_dependent = (nn.modules.batchnorm._BatchNorm, nn.modules.dropout._DropoutNd, nn.Dropout)
    for mod in net.modules():
        if isinstance(mod, mode_dependent):
            return True
        if isinstance(mod, nn.modules.instancenorm._InstanceNorm) and mod.track_running_stats:
            return True
    return False


def inference_model(net: nn.Module, device: torch.device) -> nn.Module:
    """``net`` itself when it can run as it is on ``device``; otherwise a cached copy, moved to
    ``device`` and in eval mode. ``net`` is never modified (safe across threads)."""
    on_device = all(t.device == device or (t.device.type == device.type and device.index is None)
                    for t in net.state_dict().values())
    if on_device and not (net.training and _mode_matters(net)):
        return net

    def build():
        clone = copy.deepcopy(net).to(device)
        clone.eval()
        return clone

    return cached(net, ("model", str(device)), build)


class TorchEngine:
    """The model itself: (B, V, S, S) images -> (B, D) unit descriptors, fp32 or bf16 autocast."""

    name = "torch"

    def __init__(self, net: nn.Module, precision: str, device: torch.device):
        self.net = net
        self.precision = precision
        self.device = device

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        import torch
        import torch.nn.functional as F

        cast = (torch.autocast(self.device.type, dtype=torch.bfloat16) if self.precision == "bf16"
                else contextlib.nullcontext())
        with torch.inference_mode(), cast:
            desc = self.net.embed_views(images.to(self.device))
        return F.normalize(desc.float(), dim=1)

    def embed(self, images: np.ndarray) -> np.ndarray:
        """:meth:`__call__` on a numpy (B, V, S, S) float32 array -> (B, D) float32."""
        import torch

        return self(torch.from_numpy(np.ascontiguousarray(images))).cpu().numpy()
