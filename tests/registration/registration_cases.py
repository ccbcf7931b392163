"""Shared geometry of the registration tests: rigid transforms and two scans of one scene."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rigid(seed: int) -> np.ndarray:
    """A random rigid (4, 4) transform, translation within [-1, 1] m per axis."""
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = np.random.default_rng(seed).uniform(-1, 1, 3)
    return t


def apply(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 3) points moved by the (4, 4) transform ``t``."""
    return p @ t[:3, :3].T + t[:3, 3]


def shift(v) -> np.ndarray:
    """The translation by ``v`` (3,) metres as a (4, 4) transform."""
    t = np.eye(4)
    t[:3, 3] = v
    return t


def shifted(t: np.ndarray, dx=0.0, dy=0.0, dz=0.0, deg=0.0) -> np.ndarray:
    """``t`` followed by a turn of ``deg`` about the y axis through (0, 0, 1.5) and a shift (metres)."""
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("y", deg, degrees=True).as_matrix()
    turn[:3, 3] = np.array([0.0, 0.0, 1.5]) - turn[:3, :3] @ np.array([0.0, 0.0, 1.5]) + [dx, dy, dz]
    return turn @ t


def two_scans(scene: np.ndarray, g: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene as two scans, each in its sensor's frame: ``target`` (the scene, float64), the
    source sensor's pose ``sensor`` (30 cm to the right, turned 10 degrees: the true
    source -> target transform) and ``source`` (the same surfaces in that sensor's frame, with
    2 mm of noise drawn from ``g`` when given)."""
    target = scene.astype(np.float64)
    sensor = np.eye(4)
    sensor[:3, :3] = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    sensor[:3, 3] = [0.3, 0.0, 0.0]
    source = apply(np.linalg.inv(sensor), target)
    if g is not None:
        source = source + g.normal(scale=0.002, size=target.shape)
    return target, sensor, source
