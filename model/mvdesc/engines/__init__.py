"""Network engines: what runs the CNN + fusion + embedding on rendered depth images.

An engine maps depth images (B, V, S, S) float32 metres to (B, D) float32 unit descriptors.

* ``torch`` -- the model itself, eager, fp32 or bf16 autocast; any device. The reference
  (:mod:`~mvdesc.engines.torch_engine`).
* ``openvino`` -- the same graph exported once per loaded model to OpenVINO (CPU), fp32 or
  bf16 (:mod:`~mvdesc.engines.openvino_engine`), faster than torch on the CPU.

``engine="auto"`` picks OpenVINO on CPU when the ``openvino`` package imports, torch otherwise
and on CUDA (:func:`resolve_engine`); ``precision="auto"`` is fp32. OpenVINO bf16 is faster
again but misses the fidelity bar on the shared redkitchen pair
(``tests/inference/test_published.py``, slow), so it is opt-in; it needs bf16 arithmetic in
hardware (:func:`cpu_features`), which OpenVINO otherwise emulates, slower than fp32. There is
no int8: post-training quantisation falls far below that bar.

Engines live in memory, one per (model, engine, precision, device), keyed on the model object
and refreshed when its tensors change (:mod:`~mvdesc.engines.memory`). Models are never
mutated: a model on another device or in a training mode that changes its outputs is copied
(once, cached) rather than moved or switched. The OpenVINO export and the viewpoints'
trigonometry are also kept on disk (:mod:`~mvdesc.engines.cache`, :mod:`~mvdesc.engines.trig`),
so a process that read the checkpoint as a :class:`~mvdesc.model_file.ModelFile` finds both
(:func:`model_file_engine`, :func:`read_viewpoint_trig`) and never imports torch.
"""

from __future__ import annotations

from .cache import CACHE_ENV, CACHE_FORMAT, cache_dir, cached_export, export_key, export_key_of
from .cpu import cpu_features, openvino_available
from .memory import _cache  # noqa: F401  (tests read it)
from .openvino_engine import OpenVINOEngine, openvino_model
from .selection import ENGINES, PRECISIONS, model_file_engine, network_engine, resolve_engine
from .torch_engine import TorchEngine, inference_model
from .trig import read_viewpoint_trig, write_viewpoint_trig

_openvino_model = openvino_model  # the name benchmarks/ use

__all__ = ["CACHE_ENV", "CACHE_FORMAT", "ENGINES", "PRECISIONS", "OpenVINOEngine", "TorchEngine", "cache_dir",
           "cached_export", "cpu_features", "export_key", "export_key_of", "inference_model", "model_file_engine",
           "network_engine", "openvino_available", "openvino_model", "read_viewpoint_trig", "resolve_engine",
           "write_viewpoint_trig"]
