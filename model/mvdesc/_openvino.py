"""OpenVINO, imported without its model-conversion API until that is used.

``import openvino`` imports ``openvino.tools.ovc`` for ``openvino.convert_model``: about 0.1 s of
the 0.25 s OpenVINO costs to import on this project's machines, paid by every describe and
register process, while only the first run of a checkpoint on a machine converts anything (the
export is cached on disk, :mod:`mvdesc.engines.cache`). :func:`openvino` imports OpenVINO with that
submodule held back (OpenVINO's own ``__init__`` skips it when it cannot be imported) and gives the
module a ``convert_model`` that imports the real one on first use, so ``openvino.convert_model``
works as before, in the library and in a user's code alike. An OpenVINO imported before is left
alone. Every OpenVINO import in the library goes through :func:`openvino`.
"""

from __future__ import annotations

import importlib
import importlib.abc
import sys
import threading
import types

CONVERTER = "openvino.tools.ovc"
_LOCK = threading.Lock()


class _HoldBack(importlib.abc.MetaPathFinder):
    """Refuses :data:`CONVERTER` (only while OpenVINO's ``__init__`` runs)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname == CONVERTER:
            raise ImportError(f"{CONVERTER} is imported on first use (mvdesc._openvino)")
        return None


def _convert_model(*args, **kwargs):
    """``openvino.convert_model``: imports the converter (once), then calls it."""
    from openvino.tools.ovc import convert_model

    sys.modules["openvino"].convert_model = convert_model  # later calls go straight to it
    return convert_model(*args, **kwargs)


def _import_openvino() -> types.ModuleType:
    finder = _HoldBack()
    sys.meta_path.insert(0, finder)
    try:
        import openvino as ov
    finally:
        sys.meta_path.remove(finder)
    if "convert_model" not in vars(ov):
        ov.convert_model = _convert_model
    return ov


def openvino() -> types.ModuleType:
    """The ``openvino`` module; the first call in a process that has not imported it imports it
    (:func:`_import_openvino`). Raises ImportError where OpenVINO is not installed."""
    with _LOCK:
        return importlib.import_module("openvino") if "openvino" in sys.modules else _import_openvino()
