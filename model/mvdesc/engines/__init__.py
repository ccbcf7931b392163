"""Network engines: what runs the CNN + fusion + embedding on rendered depth images.

An engine maps depth images (B, V, S, S) float32 metres to (B, D) float32 unit descriptors.

* ``torch`` -- the model itself, eager, fp32 or bf16 autocast; any device. The reference
  (:mod:`~mvdesc.engines.torch_engine`).
* ``openvino`` -- the same graph exported once per loaded model to OpenVINO (CPU), fp32 or
  bf16 (:mod:`~mvdesc.engines.openvino_engine`), faster than torch on the CPU.

``engine="auto"`` picks OpenVINO on CPU when the ``openvino`` package imports, torch otherwise
and on CUDA (:func:`resolve_engine`); ``precision="auto"`` (:func:`~mvdesc.engines.selection.auto_precision`)
is int8 on OpenVINO for a network listed in ``selection.INT8_NETWORKS`` whose int8 model ships with the
package (the bundled default) where its int8 kernels beat fp32 (VNNI, AMX int8 or AVX2,
:func:`cpu_features` ``fast_int8``), bf16 for a network listed in ``selection.BF16_NETWORKS`` (none today: the bundled
default's bf16 path lost low-overlap registrations on Kitchen, docs/results.md, "Engines and precision")
where it has bf16 arithmetic (AMX or AVX-512 bf16), and fp32 everywhere else: emulated bf16
loses, and the published weights' bf16 misses the fidelity bar
(``tests/inference/test_published.py``, slow). ``precision="fp32"`` is the reference.
``precision="int8"`` (OpenVINO, CPU) runs the network's int8 model: NNCF post-training quantisation
calibrated on simulated training scans, shipped for the bundled default or made once and kept in the
disk cache (:mod:`~mvdesc.engines.int8`); without one it is refused.

Engines live in memory, one per (model, engine, precision, device), keyed on the model object
and refreshed when its tensors change (:mod:`~mvdesc.engines.memory`). Models are never
mutated: a model on another device or in a training mode that changes its outputs is copied
(once, cached) rather than moved or switched. The OpenVINO export and the viewpoints'
trigonometry are also kept on disk (:mod:`~mvdesc.engines.cache`, :mod:`~mvdesc.engines.trig`),
so a process that read the checkpoint as a :class:`~mvdesc.model_file.ModelFile` finds both
(:func:`model_file_engine`, :func:`read_viewpoint_trig`) and never imports torch.
"""

from __future__ import annotations

from . import int8
from .cache import CACHE_ENV, CACHE_FORMAT, cache_dir, cached_export, export_key, export_key_of
from .cpu import cpu_features, openvino_available
from .memory import _cache  # noqa: F401  (tests read it)
from .openvino_engine import OpenVINOEngine, openvino_model
from .selection import ENGINES, PRECISIONS, model_file_engine, network_engine, resolve_engine
from .torch_engine import TorchEngine, inference_model
from .trig import read_viewpoint_trig, write_viewpoint_trig

_openvino_model = openvino_model  # the name benchmarks/ use

__all__ = ["CACHE_ENV", "CACHE_FORMAT", "ENGINES", "PRECISIONS", "OpenVINOEngine", "TorchEngine", "cache_dir",
           "cached_export", "cpu_features", "export_key", "export_key_of", "inference_model", "int8", "model_file_engine",
           "network_engine", "openvino_available", "openvino_model", "read_viewpoint_trig", "resolve_engine",
           "write_viewpoint_trig"]
