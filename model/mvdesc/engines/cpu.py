"""What this machine offers the network engines: whether the ``openvino`` package imports, whether
the CPU has bf16 arithmetic in hardware (AMX or AVX-512 bf16), and whether OpenVINO's int8 convolutions
beat its fp32 ones there (``fast_int8``: int8 dot products in hardware, AVX-512 VNNI, AVX-VNNI or AMX
int8, or AVX2, whose two-instruction int8 dot product oneDNN's AVX2 kernels use): precision ``auto`` may
be int8 or bf16 on OpenVINO there for a network listed for it
(:func:`~mvdesc.engines.selection.auto_precision`). Without bf16 hardware OpenVINO emulates bf16, slower
than fp32, so the OpenVINO engine warns when bf16 is asked for there."""

from __future__ import annotations

import functools


def openvino_available() -> bool:
    try:
        from .._openvino import openvino

        openvino()
    except Exception:
        return False
    return True


@functools.lru_cache(maxsize=1)
def _cpu_features() -> tuple[tuple[str, bool], ...]:
    names = ("amx_bf16", "amx_int8", "avx2", "avx512_bf16", "avx512f", "avx512_vnni", "avx_vnni")
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            flags = next((line.split(":", 1)[1].split() for line in fh if line.startswith("flags")), [])
    except OSError:
        flags = []
    return tuple((n, n in flags) for n in names)


def cpu_features() -> dict[str, bool]:
    """Which of the CPU features that decide the network's speed this machine has:
    ``amx_bf16``, ``amx_int8``, ``avx2``, ``avx512_bf16``, ``avx512f``, ``avx512_vnni``, ``avx_vnni``
    (from ``/proc/cpuinfo``; all False where it cannot be read), ``native_bf16`` (either bf16 one),
    ``native_int8`` (VNNI or AMX int8: int8 dot products in one instruction) and ``fast_int8``
    (``native_int8`` or AVX2: OpenVINO's AVX2 int8 kernels ran the bundled default's network 1.65x
    faster than its AVX2 fp32 ones, with the VNNI kernels' descriptors to a cosine of 0.9998;
    docs/results.md, "int8 without VNNI")."""
    out = dict(_cpu_features())  # read once per process: auto precision asks on every engine choice
    out["native_bf16"] = out["amx_bf16"] or out["avx512_bf16"]
    out["native_int8"] = out["avx512_vnni"] or out["avx_vnni"] or out["amx_int8"]
    out["fast_int8"] = out["native_int8"] or out["avx2"]
    return out


def openvino_native_bf16(core) -> bool:
    """Whether OpenVINO's CPU plugin (``core``, an ``openvino.Core``) reports bf16 arithmetic in
    hardware (AMX or AVX-512 bf16)."""
    try:
        return "BF16" in core.get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    except Exception:  # an OpenVINO without the property: trust /proc/cpuinfo
        return cpu_features()["native_bf16"]
