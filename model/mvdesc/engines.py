"""Network engines: what runs the CNN + fusion + embedding on rendered depth images.

An engine maps depth images (B, V, S, S) float32 metres to (B, D) float32 unit descriptors.

* ``torch`` -- the model itself, eager, fp32 or bf16 autocast; any device. The reference.
* ``openvino`` -- the same graph exported once per loaded model to OpenVINO (CPU), fp32 or
  bf16 (AMX/AVX-512 bf16 where the CPU has them). Measured on the published weights
  (``benchmarks/speed.py``), bf16 is 3-4x faster than torch fp32 and more faithful than
  torch's bf16 autocast (minimum cosine 0.995 to fp32 on 64 real keypoints).

bf16 needs bf16 arithmetic in hardware (AMX or AVX-512 bf16, :func:`cpu_features`): on an
AVX-512 CPU without it OpenVINO emulates bf16 and was measured about 3x slower than fp32 (95 vs
32 ms per keypoint, 64 keypoints, 2 threads), so the engine warns when bf16 is asked for there.

``engine="auto"`` picks OpenVINO on CPU when the ``openvino`` package imports, torch otherwise
and on CUDA; ``precision="auto"`` is fp32. OpenVINO bf16 (``precision="bf16"``) is about 3x
faster again but misses issue 9's fidelity bar on the shared redkitchen pair by one correct
match (inlier ratio 0.255 vs 0.266 exact, bar 0.01; tests/inference/test_published.py, slow), so it is
opt-in. There is no int8: NNCF post-training quantisation was measured far below that bar
(median cosine 0.81-0.91 to fp32, ``benchmarks/int8_fidelity.py``).

Exported engines live in memory, one per (model, engine, precision, device), keyed on the model
object and refreshed when its tensors change. The OpenVINO export is also kept on disk
(:func:`cache_dir`: ``$MVDESC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mvdesc`` or
``~/.cache/mvdesc``), keyed by the sha256 of the network's tensors, the input shape and the
mvdesc, torch and OpenVINO versions, together with OpenVINO's compiled-kernel cache, so a new
process skips tracing, conversion and compilation (measured in ``benchmarks/speed.py``). An
entry that does not read back, or whose recorded key differs, is rebuilt; where the folder
cannot be written the export stays in memory only. Models are never mutated: a model on
another device or in a training mode that changes its outputs is copied (once, cached) rather
than moved or switched.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import shutil
import tempfile
import threading
import warnings
import weakref
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

from .errors import InputError

ENGINES = ("auto", "torch", "openvino")
PRECISIONS = ("auto", "fp32", "bf16")

_cache: "weakref.WeakKeyDictionary[nn.Module, dict]" = weakref.WeakKeyDictionary()
_lock = threading.RLock()


def openvino_available() -> bool:
    try:
        import openvino  # noqa: F401
    except Exception:
        return False
    return True


def cpu_features() -> dict[str, bool]:
    """Which of the CPU features that decide the network's speed this machine has:
    ``amx_bf16``, ``amx_int8``, ``avx512_bf16``, ``avx512f``, ``avx512_vnni`` (from
    ``/proc/cpuinfo``; all False where it cannot be read) and ``native_bf16`` (either bf16 one)."""
    names = ("amx_bf16", "amx_int8", "avx512_bf16", "avx512f", "avx512_vnni")
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            flags = next((line.split(":", 1)[1].split() for line in fh if line.startswith("flags")), [])
    except OSError:
        flags = []
    out = {n: n in flags for n in names}
    out["native_bf16"] = out["amx_bf16"] or out["avx512_bf16"]
    return out


def _openvino_native_bf16(core) -> bool:
    """Whether OpenVINO's CPU plugin reports bf16 arithmetic in hardware (AMX or AVX-512 bf16)."""
    try:
        return "BF16" in core.get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    except Exception:  # an OpenVINO without the property: trust /proc/cpuinfo
        return cpu_features()["native_bf16"]


def resolve_engine(engine: str, precision: str, device: torch.device) -> tuple[str, str]:
    """``(engine, precision)`` after resolving ``auto`` for ``device``; validates both."""
    if engine not in ENGINES:
        raise InputError("bad_parameter", f"engine must be one of {ENGINES}, got {engine!r}")
    if precision not in PRECISIONS:
        raise InputError("bad_parameter", f"precision must be one of {PRECISIONS[1:]}, got {precision!r}")
    if engine == "auto":
        engine = "openvino" if device.type == "cpu" and openvino_available() else "torch"
    if engine == "openvino":
        if device.type != "cpu":
            raise InputError("bad_parameter", "engine 'openvino' runs on the CPU only; use engine 'torch' on CUDA")
        if not openvino_available():
            raise InputError("engine_unavailable", "engine 'openvino' was requested but the openvino package is not installed")
    if precision == "auto":
        precision = "fp32"  # bf16 is opt-in: see the module docstring
    return engine, precision


def _fingerprint(net: nn.Module) -> tuple:
    """Changes whenever a parameter or buffer is replaced or modified in place."""
    return tuple((t.data_ptr(), t._version, t.device.type) for t in net.state_dict(keep_vars=True).values())


def _cached(net: nn.Module, key: tuple, build: Callable[[], object]):
    fp = _fingerprint(net)
    with _lock:
        entries = _cache.setdefault(net, {})
        hit = entries.get(key)
        if hit is not None and hit[0] == fp:
            return hit[1]
        value = build()
        entries[key] = (fp, value)
        return value


_MODE_DEPENDENT = (nn.modules.batchnorm._BatchNorm, nn.modules.dropout._DropoutNd, nn.Dropout)


def _mode_matters(net: nn.Module) -> bool:
    """Whether ``net.training`` can change the network's output (batch norm, dropout,
    instance norm with running statistics). The MVDesc network has none of these."""
    for mod in net.modules():
        if isinstance(mod, _MODE_DEPENDENT):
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

    return _cached(net, ("model", str(device)), build)


class _Embedder(nn.Module):
    """The network part of a model as a module of its own (for export):
    (B, V, S, S) float32 -> (B, D) float32 unit descriptors."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.net.embed_views(images).float(), dim=1)


class TorchEngine:
    name = "torch"

    def __init__(self, net: nn.Module, precision: str, device: torch.device):
        self.net = net
        self.precision = precision
        self.device = device

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        cast = (torch.autocast(self.device.type, dtype=torch.bfloat16) if self.precision == "bf16"
                else contextlib.nullcontext())
        with torch.inference_mode(), cast:
            desc = self.net.embed_views(images.to(self.device))
        return F.normalize(desc.float(), dim=1)


CACHE_ENV = "MVDESC_CACHE_DIR"
CACHE_FORMAT = 1


def cache_dir() -> Path:
    """Where exported networks are kept: ``$MVDESC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mvdesc``,
    else ``~/.cache/mvdesc``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mvdesc"


def _network_sha256(net: nn.Module) -> str:
    """Digest of the tensors the exported network depends on (everything but the renderer)."""
    h = hashlib.sha256()
    for name, t in sorted(net.state_dict().items()):
        if name.startswith("renderer."):
            continue
        t = t.detach().cpu().contiguous()
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)}".encode())
        h.update(t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def export_key(net: nn.Module, image_size: int, views: int) -> dict:
    """Everything an exported network depends on; its digest names the cache entry."""
    import openvino as ov

    from . import __version__

    return {"format": CACHE_FORMAT, "network_sha256": _network_sha256(net), "input": [views, image_size, image_size],
            "rotations": net.cfg.net.num_rotations, "fusion": net.cfg.net.fusion, "mvdesc": __version__,
            "torch": torch.__version__, "openvino": ov.__version__}


def _convert(net: nn.Module, image_size: int, views: int):
    import openvino as ov

    example = torch.zeros(2, views, image_size, image_size)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer chatter about shape checks
        # export a copy: tracing must not touch the shared model (its mode, its tensors)
        model = ov.convert_model(_Embedder(copy.deepcopy(net)).eval(), example_input=example)
    model.reshape([-1, views, image_size, image_size])
    return model


def _openvino_model(net: nn.Module, image_size: int, views: int, folder: Path | None = None):
    """``net``'s network as an OpenVINO model (batch dimension dynamic), read from the disk
    cache under ``folder`` (default :func:`cache_dir`) when an entry with the same key is there,
    else converted and written there (atomically: a half-written entry is never read). The
    model is always the one read back from a saved file: saving transforms the graph, and a
    freshly converted graph computes the last bit differently (measured: 3e-8), so cached
    and uncached runs give the same descriptors only this way. An unwritable cache saves to a
    temporary folder instead."""
    import openvino as ov

    key = export_key(net, image_size, views)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]
    entry = (folder or cache_dir()) / "openvino" / digest
    core = ov.Core()
    try:
        if json.loads((entry / "key.json").read_text()) == key:
            return core.read_model(str(entry / "network.xml"))
    except Exception:  # noqa: BLE001 - missing, corrupt or foreign: rebuild below
        pass
    model = _convert(net, image_size, views)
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


class OpenVINOEngine:
    """The network exported to OpenVINO (CPU). Each call uses its own infer request, so one
    engine serves concurrent threads."""

    name = "openvino"

    def __init__(self, model, precision: str):
        import openvino as ov

        self.precision = precision
        hint = "bf16" if precision == "bf16" else "f32"
        core = ov.Core()
        kernels = cache_dir() / "openvino-kernels"
        with contextlib.suppress(OSError):  # OpenVINO's compiled-kernel cache, where writable
            kernels.mkdir(parents=True, exist_ok=True)
            if os.access(kernels, os.W_OK):
                core.set_property({"CACHE_DIR": str(kernels)})
        if precision == "bf16" and not _openvino_native_bf16(core):
            # measured on an AVX-512 CPU without bf16 units: OpenVINO bf16 about 3x SLOWER than fp32
            warnings.warn("this CPU has no bf16 arithmetic in hardware (AMX or AVX-512 bf16): OpenVINO emulates "
                          "bf16 and is slower than fp32 here; use precision fp32", RuntimeWarning, stacklevel=3)
        self.compiled = core.compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": hint, "PERFORMANCE_HINT": "LATENCY"})

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        x = images.detach().to(torch.float32).cpu().contiguous().numpy()
        request = self.compiled.create_infer_request()
        out = request.infer({0: x})[0]
        return torch.from_numpy(out.copy())


def network_engine(net: nn.Module, engine: str = "auto", precision: str = "auto",
                   device: torch.device | str = "cpu") -> TorchEngine | OpenVINOEngine:
    """The engine that runs ``net``'s network on ``device`` (see the module docstring)."""
    dev = torch.device(device)
    name, prec = resolve_engine(engine, precision, dev)
    model = inference_model(net, dev)
    if name == "torch":
        return TorchEngine(model, prec, dev)
    cfg = net.cfg.render

    def build():
        converted = _cached(net, ("openvino-model",), lambda: _openvino_model(model, cfg.image_size, cfg.num_views))
        return OpenVINOEngine(converted, prec)

    return _cached(net, ("openvino", prec), build)
