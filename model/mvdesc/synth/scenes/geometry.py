"""Floor-plan geometry of a generated room: furniture footprints (oriented rectangles on the
floor) and the horizontal surfaces clutter stands on. World frame: metres, z up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Footprint:
    """A furniture item's floor footprint: centre (x, y), half sizes (a, b) along its own
    axes, and yaw (radians) of its first axis from world x. Metres."""

    cx: float
    cy: float
    a: float
    b: float
    yaw: float

    def corners(self) -> np.ndarray:
        """(4, 2) corner coordinates."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        ax = np.array([c, s]) * self.a
        bx = np.array([-s, c]) * self.b
        ctr = np.array([self.cx, self.cy])
        return np.stack([ctr + ax + bx, ctr - ax + bx, ctr - ax - bx, ctr + ax - bx])

    def grown(self, margin: float) -> "Footprint":
        return Footprint(self.cx, self.cy, self.a + margin, self.b + margin, self.yaw)

    def overlaps(self, other: "Footprint") -> bool:
        """Separating-axis test of the two oriented rectangles."""
        p, q = self.corners(), other.corners()
        for fp in (self, other):
            c, s = np.cos(fp.yaw), np.sin(fp.yaw)
            for axis in (np.array([c, s]), np.array([-s, c])):
                pp, qq = p @ axis, q @ axis
                if pp.max() < qq.min() or qq.max() < pp.min():
                    return False
        return True

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 2) points lie inside."""
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - [self.cx, self.cy]
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        u = d @ np.array([c, s])
        v = d @ np.array([-s, c])
        return (np.abs(u) <= self.a) & (np.abs(v) <= self.b)


@dataclass(frozen=True)
class Surface:
    """A horizontal support surface for clutter: centre (x, y, z top), half sizes (a, b), yaw,
    and the free height above it (metres)."""

    cx: float
    cy: float
    z: float
    a: float
    b: float
    yaw: float
    clearance: float


def _local(fp: Footprint, u: float, v: float) -> np.ndarray:
    """World (x, y) of the point (u, v) in a footprint's own axes."""
    c, s = np.cos(fp.yaw), np.sin(fp.yaw)
    return np.array([fp.cx + c * u - s * v, fp.cy + s * u + c * v])
