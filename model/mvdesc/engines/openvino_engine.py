"""The OpenVINO engine: the network exported once per model to OpenVINO (CPU), fp32 or bf16.

The export is kept on disk (:mod:`mvdesc.engines.cache`) together with OpenVINO's
compiled-kernel cache, written atomically; where the cache folder cannot be written the export
stays in memory only. The model that runs is always the one read back from a saved file, so
cached and uncached runs give the same descriptors.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import shutil
import tempfile
import threading
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .cache import cache_dir, cached_export, entry_path, export_key
from .cpu import openvino_native_bf16

if TYPE_CHECKING:  # torch is imported where a torch model is used, never for a ModelFile
    import torch
    from torch import nn


def embedder(net: nn.Module) -> nn.Module:
    """The network part of a model as a module of its own (for export):
    (B, V, S, S) float32 -> (B, D) float32 unit descriptors."""
    import torch.nn.functional as F
    from torch import nn

    class Embedder(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, images):
            return F.normalize(self.net.embed_views(images).float(), dim=1)

    return Embedder()


def convert(net: nn.Module, image_size: int, views: int):
    """``net``'s network traced and converted to an OpenVINO model, batch dimension dynamic."""
    import torch

    from .._openvino import openvino

    ov = openvino()

    example = torch.zeros(2, views, image_size, image_size)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer chatter about shape checks
        # export a copy: tracing must not touch the shared model (its mode, its tensors)
        model = ov.convert_model(embedder(copy.deepcopy(net)).eval(), example_input=example)
    model.reshape([-1, views, image_size, image_size])
    return model


def openvino_model(net: nn.Module, image_size: int, views: int, folder: Path | None = None):
    """``net``'s network as an OpenVINO model (batch dimension dynamic), read from the disk
    cache under ``folder`` (default :func:`~mvdesc.engines.cache.cache_dir`) when an entry with
    the same key is there, else converted and written there (atomically: a half-written entry
    is never read). The model is always the one read back from a saved file: saving transforms
    the graph, and a freshly converted graph computes the last bit differently, so cached and
    uncached runs give the same descriptors only this way. An unwritable cache saves to a
    temporary folder instead."""
    from .._openvino import openvino

    ov = openvino()

    key = export_key(net, image_size, views)
    entry = entry_path(folder, "openvino", key)
    core = ov.Core()
    cached = cached_export(key, folder)
    if cached is not None:
        return cached
    model = convert(net, image_size, views)
    tmp = entry.with_name(f"{entry.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        tmp.mkdir(parents=True, exist_ok=True)
        ov.save_model(model, str(tmp / "network.xml"), compress_to_fp16=False)
        (tmp / "key.json").write_text(json.dumps(key, sort_keys=True))
        shutil.rmtree(entry, ignore_errors=True)  # a corrupt or foreign entry
        os.replace(tmp, entry)
        return core.read_model(str(entry / "network.xml"))
    except OSError:  # unwritable cache (read-only home, full disk, a racing writer): a private copy
        shutil.rmtree(tmp, ignore_errors=True)
    with tempfile.TemporaryDirectory(prefix="mvdesc-ov-", ignore_cleanup_errors=True) as private:
        ov.save_model(model, os.path.join(private, "network.xml"), compress_to_fp16=False)
        core.set_property({"ENABLE_MMAP": False})  # read the weights into memory: the folder goes
        return core.read_model(os.path.join(private, "network.xml"))


def engine_threads() -> int | None:
    """The inference threads an OpenVINO engine built now may use: ``OMP_NUM_THREADS`` when it is
    a positive integer (as torch and the BLAS libraries read it; the executors' workers set it),
    else None (OpenVINO's own choice, every core). The descriptors do not depend on it."""
    v = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(v) if v.isdigit() and int(v) > 0 else None


class OpenVINOEngine:
    """The network exported to OpenVINO (CPU). Each call holds an infer request of its own for its
    duration, so one engine serves concurrent threads; requests are kept for the next calls
    (making one costs about as much as running a batch of 32 keypoints)."""

    name = "openvino"

    def __init__(self, model, precision: str, threads: int | None = None):
        from .._openvino import openvino

        ov = openvino()

        self.precision = precision
        hint = "bf16" if precision == "bf16" else "f32"
        core = ov.Core()
        kernels = cache_dir() / "openvino-kernels"
        with contextlib.suppress(OSError):  # OpenVINO's compiled-kernel cache, where writable
            kernels.mkdir(parents=True, exist_ok=True)
            if os.access(kernels, os.W_OK):
                core.set_property({"CACHE_DIR": str(kernels)})
        if precision == "bf16" and not openvino_native_bf16(core):
            # without bf16 units OpenVINO emulates bf16, slower than fp32
            warnings.warn("this CPU has no bf16 arithmetic in hardware (AMX or AVX-512 bf16): OpenVINO emulates "
                          "bf16 and is slower than fp32 here; use precision fp32", RuntimeWarning, stacklevel=3)
        config = {"INFERENCE_PRECISION_HINT": hint, "PERFORMANCE_HINT": "LATENCY"}
        if threads is not None:  # a worker of a pool: its share of the cores, not all of them
            config["INFERENCE_NUM_THREADS"] = threads
        self.threads = threads
        self.compiled = core.compile_model(model, "CPU", config)
        self._idle: list = []  # infer requests no call holds now
        self._idle_lock = threading.Lock()

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        import torch

        return torch.from_numpy(self.embed(images.detach().to(torch.float32).cpu().numpy()))

    def embed(self, images: np.ndarray) -> np.ndarray:
        """(B, V, S, S) float32 depth images -> (B, D) float32 unit descriptors (a new array)."""
        with self._idle_lock:
            request = self._idle.pop() if self._idle else None
        if request is None:
            request = self.compiled.create_infer_request()
        try:
            # copied out: the request's output buffer is overwritten by its next call
            return request.infer({0: np.ascontiguousarray(images, dtype=np.float32)}, share_inputs=True)[0].copy()
        finally:
            with self._idle_lock:
                self._idle.append(request)
