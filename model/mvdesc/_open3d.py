"""Open3D, imported on first use (it is slow to import) and made quiet."""

from __future__ import annotations


def open3d():
    """The ``open3d`` module with its console output limited to errors."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d
