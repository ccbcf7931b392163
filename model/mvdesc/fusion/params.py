"""The fusion recipe's settings (:class:`FusionParams`) and its name."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import InputError

RECIPE = "3dmatch-depth-fusion/1"


@dataclass(frozen=True)
class FusionParams:
    """The recipe's settings. Lengths in metres; ``grid`` voxels (x, y, z); ``origin`` the centre
    of voxel (0, 0, 0) in the base frame; depth image values are divided by ``depth_scale`` and
    values above ``max_depth`` are invalid; surface voxels have ``|tsdf| < tsdf_threshold`` and
    weight strictly greater than ``min_weight``."""

    voxel_size: float = 0.006
    truncation: float = 0.03
    grid: tuple[int, int, int] = (500, 500, 500)
    origin: tuple[float, float, float] = (-1.5, -1.5, 0.5)
    max_depth: float = 6.0
    depth_scale: float = 1000.0
    tsdf_threshold: float = 0.2
    min_weight: float = 1

    def check(self) -> "FusionParams":
        """Raise ``InputError("bad_parameter")`` for non-physical settings; return self."""
        grid = tuple(int(g) for g in self.grid)
        if len(grid) != 3 or any(g < 1 or g > 4096 for g in grid) or tuple(self.grid) != grid:
            raise InputError("bad_parameter", f"grid must be 3 integers in [1, 4096], got {self.grid!r}")
        if len(tuple(self.origin)) != 3 or not np.all(np.isfinite(np.asarray(self.origin, dtype=np.float64))):
            raise InputError("bad_parameter", f"origin must be 3 finite numbers (metres), got {self.origin!r}")
        for name in ("voxel_size", "truncation", "max_depth", "depth_scale", "tsdf_threshold"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise InputError("bad_parameter", f"{name} must be a positive number, got {getattr(self, name)!r}")
        if not np.isfinite(float(self.min_weight)) or float(self.min_weight) < 0:
            raise InputError("bad_parameter", f"min_weight must be >= 0, got {self.min_weight!r}")
        return self

    @classmethod
    def for_voxel(cls, voxel_size: float, truncation: float | None = None) -> "FusionParams":
        """The recipe's settings at another voxel size, as ``mvdesc synth`` fuses: the grid keeps
        the recipe's 3 m cube (``round(500 * 0.006 / voxel_size)`` voxels a side), the
        truncation is ``truncation`` metres, default 5 voxels (the recipe's 0.03 m at 6 mm).
        ``InputError("bad_parameter")`` outside voxel sizes 0.002-0.1 m or truncations of
        2 voxels to 0.5 m (the ranges ``mvdesc synth`` accepts)."""
        if not 0.002 <= voxel_size <= 0.1:
            raise InputError("bad_parameter", "--voxel-size must be in [0.002, 0.1] metres")
        base = cls()
        n = int(round(base.grid[0] * base.voxel_size / voxel_size))
        trunc = 5 * voxel_size if truncation is None else truncation
        if not 2 * voxel_size <= trunc <= 0.5:
            raise InputError("bad_parameter", "--truncation must be at least 2 voxels and at most 0.5 m")
        return replace(base, voxel_size=voxel_size, truncation=trunc, grid=(n, n, n))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["grid"] = [int(g) for g in self.grid]
        d["origin"] = [float(o) for o in self.origin]
        return d
