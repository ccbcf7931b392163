"""Open3D, imported on first use (it is slow to import) and made quiet; the lock over its
process-wide state; point clouds from arrays."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import threading
import types

import numpy as np

# Open3D's random generator and thread limit are process-wide: seeding, limiting and running a
# seeded Open3D RANSAC must not interleave between threads, or a concurrent request could change
# another's hypotheses. Every such call holds this lock.
RNG_LOCK = threading.Lock()

# What ``open3d.visualization.draw_plotly`` imports at Open3D's import for its browser viewer:
# Dash and Plotly take about 0.2 s of the 0.45 s Open3D costs to import, and nothing here draws.
VIEWER_MODULES = ("dash", "plotly", "plotly.graph_objects")
_IMPORT_LOCK = threading.Lock()


class _Deferred:
    """A stand-in for ``module.attr`` (``attr`` None: the module itself) that imports the real
    thing on first use (an attribute, a call), so Open3D's viewer works unchanged when used."""

    __slots__ = ("_module", "_attr")

    def __init__(self, module: str, attr: str | None = None):
        object.__setattr__(self, "_module", module)
        object.__setattr__(self, "_attr", attr)

    def _target(self):
        obj = importlib.import_module(self._module)
        return obj if self._attr is None else getattr(obj, self._attr)

    def __getattr__(self, name: str):
        return getattr(self._target(), name)

    def __call__(self, *args, **kwargs):
        return self._target()(*args, **kwargs)

    def __repr__(self) -> str:
        return f"<deferred {self._module}{'.' + self._attr if self._attr else ''}>"


class _Placeholder(types.ModuleType):
    """What ``import dash`` / ``import plotly.graph_objects`` gives while Open3D is imported:
    every name is a :class:`_Deferred` of the real module's."""

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Deferred(self.__name__, name)


class _ViewerFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Serves :class:`_Placeholder` modules for :data:`VIEWER_MODULES` of packages not yet imported
    (a package already imported keeps its own submodules)."""

    def __init__(self):
        self.deferred = {m for m in VIEWER_MODULES if m.partition(".")[0] not in sys.modules}
        self.served: list[str] = []

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in self.deferred:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, is_package=fullname != "plotly.graph_objects")

    def create_module(self, spec):
        mod = _Placeholder(spec.name)
        if spec.submodule_search_locations is not None:
            mod.__path__ = []
        self.served.append(spec.name)
        return mod

    def exec_module(self, module):
        pass


def _import_open3d():
    """``import open3d`` with its viewer's Dash and Plotly deferred to their first use (see
    :data:`VIEWER_MODULES`); the placeholders leave ``sys.modules`` afterwards, so a later
    ``import dash`` anywhere gets the real package."""
    finder = _ViewerFinder()
    sys.meta_path.insert(0, finder)
    try:
        import open3d as o3d
    finally:
        sys.meta_path.remove(finder)
        for name in finder.served:
            if isinstance(sys.modules.get(name), _Placeholder):
                del sys.modules[name]
    return o3d


def open3d():
    """The ``open3d`` module with its console output limited to errors. The first call in a
    process that has not imported it imports it (:func:`_import_open3d`)."""
    with _IMPORT_LOCK:  # import_module waits for an import another thread has under way
        o3d = importlib.import_module("open3d") if "open3d" in sys.modules else _import_open3d()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def point_cloud(points: np.ndarray, normals: np.ndarray | None = None):
    """An Open3D ``PointCloud`` of ``points`` (N, 3), with ``normals`` (N, 3) when given; float64."""
    o3d = open3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd
