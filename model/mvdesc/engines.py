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

Without torch: building the OpenVINO engine of a torch model also keeps its viewpoints'
trigonometry on disk (:func:`write_viewpoint_trig`, keyed by the renderer's tensors and torch's
version: torch's float32 ``sin``/``cos`` are not numpy's, bit for bit). A later process that read
the checkpoint as a :class:`~mvdesc.model_file.ModelFile` finds both by the file's tensors
(:func:`model_file_engine`, :func:`read_viewpoint_trig`) and never imports torch; where either is
missing (a machine's first run of a checkpoint), :func:`mvdesc.inference.describe` loads the
torch model, which writes them.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import shutil
import sys
import tempfile
import threading
import warnings
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from .errors import InputError
from .model_file import ModelFile, part_sha256

if TYPE_CHECKING:  # torch is imported where a torch model is used, never for a ModelFile
    import torch
    from torch import nn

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


def resolve_engine(engine: str, precision: str, device) -> tuple[str, str]:
    """``(engine, precision)`` after resolving ``auto`` for ``device`` (a ``torch.device`` or
    ``"cpu"``/``"cuda"``); validates both."""
    kind = getattr(device, "type", str(device).split(":")[0])
    if engine not in ENGINES:
        raise InputError("bad_parameter", f"engine must be one of {ENGINES}, got {engine!r}")
    if precision not in PRECISIONS:
        raise InputError("bad_parameter", f"precision must be one of {PRECISIONS[1:]}, got {precision!r}")
    if engine == "auto":
        engine = "openvino" if kind == "cpu" and openvino_available() else "torch"
    if engine == "openvino":
        if kind != "cpu":
            raise InputError("bad_parameter", "engine 'openvino' runs on the CPU only; use engine 'torch' on CUDA")
        if not openvino_available():
            raise InputError("engine_unavailable", "engine 'openvino' was requested but the openvino package is not installed")
    if precision == "auto":
        precision = "fp32"  # bf16 is opt-in: see the module docstring
    return engine, precision


def _fingerprint(net) -> tuple:
    """Changes whenever a parameter or buffer is replaced or modified in place (a torch model);
    a :class:`~mvdesc.model_file.ModelFile`'s tensors are read-only: its digest."""
    if isinstance(net, ModelFile):
        return (net.sha256,)
    return tuple((t.data_ptr(), t._version, t.device.type) for t in net.state_dict(keep_vars=True).values())


def _cached(net, key: tuple, build: Callable[[], object]):
    fp = _fingerprint(net)
    with _lock:
        entries = _cache.setdefault(net, {})
        hit = entries.get(key)
        if hit is not None and hit[0] == fp:
            return hit[1]
        value = build()
        entries[key] = (fp, value)
        return value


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

    return _cached(net, ("model", str(device)), build)


def _embedder(net: nn.Module) -> nn.Module:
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


CACHE_ENV = "MVDESC_CACHE_DIR"
CACHE_FORMAT = 1


def cache_dir() -> Path:
    """Where exported networks are kept: ``$MVDESC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mvdesc``,
    else ``~/.cache/mvdesc``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mvdesc"


def _numpy_state(net: nn.Module) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().contiguous().numpy() for k, v in net.state_dict().items()}


def _torch_version() -> str:
    """torch's version, without importing torch (the torch-free path checks the caches' keys)."""
    if "torch" in sys.modules:
        return sys.modules["torch"].__version__
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("torch")
    except PackageNotFoundError:
        return "none"


def export_key_of(network_sha256: str, cfg, image_size: int, views: int) -> dict:
    """Everything an exported network depends on (its tensors' digest, ``cfg`` a
    :class:`~mvdesc.config.ModelConfig`, the input shape, the versions); its digest names the
    cache entry."""
    import openvino as ov

    from . import __version__

    return {"format": CACHE_FORMAT, "network_sha256": network_sha256, "input": [views, image_size, image_size],
            "rotations": cfg.net.num_rotations, "fusion": cfg.net.fusion, "mvdesc": __version__,
            "torch": _torch_version(), "openvino": ov.__version__}


def _network_sha256(net: nn.Module) -> str:
    """Digest of the tensors the exported network depends on (everything but the renderer)."""
    return part_sha256(_numpy_state(net), renderer=False)


def export_key(net: nn.Module, image_size: int, views: int) -> dict:
    """:func:`export_key_of` a torch model (the digest of its tensors but the renderer's)."""
    return export_key_of(_network_sha256(net), net.cfg, image_size, views)


def _entry(folder: Path | None, kind: str, key: dict) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]
    return (folder or cache_dir()) / kind / digest


def cached_export(key: dict, folder: Path | None = None):
    """The OpenVINO model of the disk-cache entry with ``key`` (:func:`export_key_of`), or None
    when there is none (missing, corrupt or written for another key)."""
    import openvino as ov

    entry = _entry(folder, "openvino", key)
    try:
        if json.loads((entry / "key.json").read_text()) == key:
            return ov.Core().read_model(str(entry / "network.xml"))
    except Exception:  # noqa: BLE001 - missing, corrupt or foreign
        pass
    return None


TRIG_FORMAT = 1


def _trig_key(renderer_sha256: str) -> dict:
    return {"format": TRIG_FORMAT, "renderer_sha256": renderer_sha256, "torch": _torch_version()}


def write_viewpoint_trig(net: nn.Module, folder: Path | None = None) -> None:
    """Keep ``net``'s :meth:`~mvdesc.render.renderer.MultiViewRenderer.viewpoint_trig` in the
    disk cache, keyed by the renderer's tensors and torch's version, for processes that build
    their cameras without torch (:func:`read_viewpoint_trig`). Written atomically; an
    unwritable cache is skipped (those processes then load torch)."""
    key = _trig_key(part_sha256(_numpy_state(net), renderer=True))
    path = _entry(folder, "cameras", key).with_suffix(".npz")
    if read_viewpoint_trig_entry(path, key) is not None:
        return
    trig = net.renderer.viewpoint_trig()
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, key=np.array(json.dumps(key, sort_keys=True)), **trig)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()


def read_viewpoint_trig_entry(path: Path, key: dict) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if json.loads(str(z["key"])) != key:
                return None
            return {k: z[k] for k in z.files if k != "key"}
    except Exception:  # noqa: BLE001 - missing, corrupt or foreign
        return None


def read_viewpoint_trig(mf: ModelFile, folder: Path | None = None) -> dict[str, np.ndarray] | None:
    """The viewpoint trigonometry :func:`write_viewpoint_trig` kept for ``mf``'s renderer, or
    None when this torch version has not written it yet."""
    key = _trig_key(part_sha256(mf.tensors, renderer=True))
    return read_viewpoint_trig_entry(_entry(folder, "cameras", key).with_suffix(".npz"), key)


def _convert(net: nn.Module, image_size: int, views: int):
    import openvino as ov
    import torch

    example = torch.zeros(2, views, image_size, image_size)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer chatter about shape checks
        # export a copy: tracing must not touch the shared model (its mode, its tensors)
        model = ov.convert_model(_embedder(copy.deepcopy(net)).eval(), example_input=example)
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
    entry = _entry(folder, "openvino", key)
    core = ov.Core()
    cached = cached_export(key, folder)
    if cached is not None:
        return cached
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
        import torch

        return torch.from_numpy(self.embed(images.detach().to(torch.float32).cpu().numpy()))

    def embed(self, images: np.ndarray) -> np.ndarray:
        """(B, V, S, S) float32 depth images -> (B, D) float32 unit descriptors (a new array)."""
        request = self.compiled.create_infer_request()
        return request.infer({0: np.ascontiguousarray(images, dtype=np.float32)})[0].copy()


def network_engine(net: nn.Module, engine: str = "auto", precision: str = "auto",
                   device: torch.device | str = "cpu") -> TorchEngine | OpenVINOEngine:
    """The engine that runs ``net``'s network on ``device`` (see the module docstring). Building
    the OpenVINO engine also keeps the viewpoints' trigonometry on disk
    (:func:`write_viewpoint_trig`), so that later processes can run without torch."""
    import torch

    dev = torch.device(device)
    name, prec = resolve_engine(engine, precision, dev)
    model = inference_model(net, dev)
    if name == "torch":
        return TorchEngine(model, prec, dev)
    cfg = net.cfg.render

    def build():
        converted = _cached(net, ("openvino-model",), lambda: _openvino_model(model, cfg.image_size, cfg.num_views))
        write_viewpoint_trig(model)
        return OpenVINOEngine(converted, prec)

    return _cached(net, ("openvino", prec), build)


def model_file_engine(mf: ModelFile, engine: str = "auto", precision: str = "auto") -> OpenVINOEngine | None:
    """The OpenVINO engine of a checkpoint read without torch, from the disk cache (CPU), or None
    when torch is needed: the engine resolves to torch, OpenVINO is not installed, or this
    network has not been exported yet (the first run of a checkpoint exports it)."""
    name, prec = resolve_engine(engine, precision, "cpu")
    if name != "openvino":
        return None
    cfg = mf.cfg.render

    def build():
        model = cached_export(export_key_of(part_sha256(mf.tensors, renderer=False), mf.cfg, cfg.image_size,
                                            cfg.num_views))
        return None if model is None else OpenVINOEngine(model, prec)

    return _cached(mf, ("openvino", prec), build)
