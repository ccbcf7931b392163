"""Which engine runs a model's network: the choice of ``auto`` and the engines built once per
(model, engine, precision, device) (:mod:`mvdesc.engines.memory`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import InputError
from ..model_file import ModelFile, part_sha256
from .cache import cached_export, export_key, export_key_of, network_sha256
from .cpu import cpu_features, openvino_available
from .int8 import cached_int8, int8_key, require_int8, ships_int8
from .memory import cached
from .openvino_engine import OpenVINOEngine, engine_threads, openvino_model
from .torch_engine import TorchEngine, inference_model
from .trig import write_viewpoint_trig

if TYPE_CHECKING:  # torch is imported where a torch model is used, never for a ModelFile
    import torch
    from torch import nn

ENGINES = ("auto", "torch", "openvino")
PRECISIONS = ("auto", "fp32", "bf16", "int8")


# Networks (the digest of a checkpoint's tensors but the renderer's, engines.cache.network_sha256)
# whose bf16 path keeps registration within the paired noise on held-out data, so that "auto" may
# run them in bf16. Empty: the bundled default's bf16 path kept Kitchen's inlier ratio but lost
# low-overlap registrations (docs/results.md, "Engines and precision"), and the published weights'
# bf16 misses the fidelity bar (tests/inference/test_published.py, slow). bf16 stays --precision bf16.
BF16_NETWORKS: frozenset[str] = frozenset()

# Networks whose int8 model (engines.int8's recipe) ships with the package and kept registration
# within the paired noise of fp32 on Kitchen and on validation rooms, so that "auto" may run them in
# int8 where its int8 kernels beat fp32 (AVX2 and up): the bundled default (docs/results.md, "int8 on
# AVX-512 VNNI" and "int8 without VNNI").
INT8_NETWORKS: frozenset[str] = frozenset({"2ffe8482ac1672cda1fb8f147906529eb20dbd890a1263194f3212cdb72c49a7"})


def auto_precision(engine: str, network: str | None = None) -> str:
    """What ``precision="auto"`` means for a resolved ``engine`` and a network of digest
    ``network``: on the OpenVINO engine, int8 for a network of :data:`INT8_NETWORKS` whose int8
    model ships (:func:`~mvdesc.engines.int8.ships_int8`) where OpenVINO's int8 kernels beat its
    fp32 ones (:func:`~mvdesc.engines.cpu.cpu_features` ``fast_int8``: VNNI, AMX int8 or AVX2),
    bf16 for a network of :data:`BF16_NETWORKS` where the CPU has bf16 arithmetic (AMX or AVX-512
    bf16); fp32 elsewhere (emulated bf16 loses; torch's bf16 autocast on the CPU gains little, and
    CUDA keeps the reference precision)."""
    if engine != "openvino" or network is None:
        return "fp32"
    feats = cpu_features()
    if network in INT8_NETWORKS and feats["fast_int8"] and ships_int8(network):
        return "int8"
    return "bf16" if network in BF16_NETWORKS and feats["native_bf16"] else "fp32"


def resolve_engine(engine: str, precision: str, device, network: str | None = None) -> tuple[str, str]:
    """``(engine, precision)`` after resolving ``auto`` for ``device`` (a ``torch.device`` or
    ``"cpu"``/``"cuda"``) and the network of digest ``network`` (precision: :func:`auto_precision`);
    validates both."""
    kind = getattr(device, "type", str(device).split(":")[0])
    if engine not in ENGINES:
        raise InputError("bad_parameter", f"engine must be one of {ENGINES}, got {engine!r}")
    if precision not in PRECISIONS:
        raise InputError("bad_parameter", f"precision must be one of {PRECISIONS[1:]}, got {precision!r}")
    if precision == "int8" and (kind != "cpu" or engine == "torch"):
        raise InputError("bad_parameter", "precision int8 runs on the OpenVINO engine (CPU) only")
    if engine == "auto":
        engine = "openvino" if kind == "cpu" and (openvino_available() or precision == "int8") else "torch"
    if engine == "openvino":
        if kind != "cpu":
            raise InputError("bad_parameter", "engine 'openvino' runs on the CPU only; use engine 'torch' on CUDA")
        if not openvino_available():
            raise InputError("engine_unavailable", "engine 'openvino' was requested but the openvino package is not installed")
    if precision == "auto":
        precision = auto_precision(engine, network)
    return engine, precision


def resolve_for(net: nn.Module, engine: str = "auto", precision: str = "auto", device="cpu") -> tuple[str, str]:
    """:func:`resolve_engine` for the torch model ``net`` (its network's digest, which ``auto``
    precision on the CPU depends on, computed once per model): what :func:`network_engine` builds."""
    kind = getattr(device, "type", str(device).split(":")[0])
    auto_cpu = precision == "auto" and kind == "cpu"
    digest = cached(net, ("network-sha256",), lambda: network_sha256(net)) if auto_cpu else None
    return resolve_engine(engine, precision, device, digest)


def network_engine(net: nn.Module, engine: str = "auto", precision: str = "auto",
                   device: torch.device | str = "cpu") -> TorchEngine | OpenVINOEngine:
    """The engine that runs ``net``'s network on ``device`` (see :mod:`mvdesc.engines`). Building
    the OpenVINO engine also keeps the viewpoints' trigonometry on disk
    (:func:`~mvdesc.engines.trig.write_viewpoint_trig`), so that later processes can run without torch."""
    import torch

    dev = torch.device(device)
    name, prec = resolve_for(net, engine, precision, dev)
    model = inference_model(net, dev)
    if name == "torch":
        return TorchEngine(model, prec, dev)
    cfg = net.cfg.render

    def build():
        converted = cached(net, ("openvino-model",), lambda: openvino_model(model, cfg.image_size, cfg.num_views))
        write_viewpoint_trig(model)
        if prec == "int8":  # shipped, or made once by engines.int8.quantise; asked for and missing: refused
            key = int8_key(export_key(model, cfg.image_size, cfg.num_views))
            q = cached_int8(key) if precision == "auto" else require_int8(key)
            if q is None:  # auto chose int8 for this network, but not for this input shape: the reference instead
                return OpenVINOEngine(converted, "fp32", threads)
            converted = q
        return OpenVINOEngine(converted, prec, threads)

    threads = engine_threads()
    # an int8 that auto chose may fall back to fp32 (build): never the engine an explicit int8 gets
    return cached(net, ("openvino", prec, threads, precision == "auto" and prec == "int8"), build)


def model_file_engine(mf: ModelFile, engine: str = "auto", precision: str = "auto") -> OpenVINOEngine | None:
    """The OpenVINO engine of a checkpoint read without torch, from the disk cache (CPU), or None
    when torch is needed: the engine resolves to torch, OpenVINO is not installed, or this
    network has not been exported yet (the first run of a checkpoint exports it)."""
    digest = cached(mf, ("network-sha256",), lambda: part_sha256(mf.tensors, renderer=False))
    name, prec = resolve_engine(engine, precision, "cpu", digest)
    if name != "openvino":
        return None
    cfg = mf.cfg.render

    def build():
        key = export_key_of(digest, mf.cfg, cfg.image_size, cfg.num_views)
        model = cached_int8(int8_key(key)) if prec == "int8" else cached_export(key)
        return None if model is None else OpenVINOEngine(model, prec, threads)

    threads = engine_threads()
    return cached(mf, ("openvino", prec, threads), build)
