"""Hand-held-like smooth camera trajectories inside a generated room.

A person walks slowly through the free floor (``Room.is_free``) holding the camera at chest to
eye height and sweeps it over the room. Key poses one second apart come from a random walk:
position steps of 0.15-0.45 m with a persistent heading (turning by N(0, 20 deg)), camera height 1.2-1.7 m (drifting by a few
cm); the camera mostly looks at a piece of furniture 1-4 m away (turning at most 45 deg per
second), else sweeps on (yaw N(0, 23 deg) per second) toward at least ``min_view`` metres of room;
pitch -50..5 deg, roll N(0, 3 deg). Frames between key poses follow a uniform cubic
B-spline (C2-smooth position and angles) sampled at ``fps`` (30 Hz, so 50 frames = 1.67 s, one
3DMatch fragment), plus a small hand tremor (a finer B-spline of +-2 mm / +-0.3 deg).

Poses are camera-to-world (4, 4) float64 in the OpenCV camera convention (x right, y down,
z forward) with the world's z up.
"""

from __future__ import annotations

import numpy as np

from .scenes import Room

FPS = 30.0


def _bspline(ctrl: np.ndarray, samples_per_segment: int) -> np.ndarray:
    """Uniform cubic B-spline through (K, D) control points: ((K - 3) * s, D) samples."""
    u = np.arange(samples_per_segment) / samples_per_segment
    basis = np.stack([(1 - u) ** 3, 3 * u ** 3 - 6 * u ** 2 + 4, -3 * u ** 3 + 3 * u ** 2 + 3 * u + 1, u ** 3], 1) / 6.0
    segs = [basis @ ctrl[i:i + 4] for i in range(len(ctrl) - 3)]
    return np.concatenate(segs, 0)


def look_rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) camera-to-world rotations: the camera looks along (yaw, pitch) (radians; yaw
    from world x toward y, pitch up from horizontal), rolled by ``roll`` about its view axis."""
    f = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right, axis=-1, keepdims=True)
    down = np.cross(f, right)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    x = c * right + s * down
    y = -s * right + c * down
    return np.stack([x, y, f], -1)


def _view_room(room: Room, xy: np.ndarray, yaw: float) -> float:
    """Horizontal distance from xy to the room's walls along yaw (metres)."""
    w, d, _ = room.size
    dx, dy = np.cos(yaw), np.sin(yaw)
    ts = []
    for lim, p, q in ((w, xy[0], dx), (d, xy[1], dy)):
        if abs(q) > 1e-9:
            ts.append(((lim if q > 0 else 0.0) - p) / q)
    return float(min(ts))


def hand_held(room: Room, n_frames: int, rng: np.random.Generator, fps: float = FPS, min_view: float = 1.5,
              margin: float = 0.35) -> np.ndarray:
    """(n_frames, 4, 4) camera-to-world poses of one continuous hand-held sweep of ``room``;
    every frame's position is at least ``margin`` / 2 from the walls and the furniture."""
    for _attempt in range(20):
        poses = _sweep(room, n_frames, rng, fps, min_view, margin)
        if room.is_free(poses[:, :2, 3], margin / 2).all():
            return poses
    raise RuntimeError(f"{room.name}: could not fit a trajectory into the free floor")


def _sweep(room: Room, n_frames: int, rng: np.random.Generator, fps: float, min_view: float, margin: float) -> np.ndarray:
    per = int(round(fps))  # key poses one second apart
    n_keys = int(np.ceil(n_frames / per)) + 3
    w, d, _ = room.size
    for _attempt in range(200):
        cand = rng.uniform([margin, margin], [w - margin, d - margin], size=(64, 2))
        free = cand[room.is_free(cand, margin)]
        if len(free):
            break
    else:
        raise RuntimeError(f"{room.name}: no free floor to stand on")
    pos = [free[0]]
    heading = float(rng.uniform(0, 2 * np.pi))
    for _k in range(n_keys - 1):
        for _try in range(40):
            h = heading + rng.normal(0, 0.35 if _try < 10 else 2.0)
            step = rng.uniform(0.15, 0.45)
            p = pos[-1] + step * np.array([np.cos(h), np.sin(h)])
            line = pos[-1] + np.linspace(0, 1, 8)[:, None] * (p - pos[-1])
            if room.is_free(line, margin).all():
                heading = h
                break
        else:
            p = pos[-1]  # stand still for a second
        pos.append(p)
    pos = np.array(pos)
    base_h = rng.uniform(1.2, 1.7)
    z = base_h + np.cumsum(rng.normal(0, 0.03, n_keys))
    z = np.clip(z, 1.1, min(1.8, room.size[2] - 0.3))
    targets = np.array([[fp.cx, fp.cy] for fp in room.footprints]).reshape(-1, 2)
    yaw = np.empty(n_keys)
    pitch = np.empty(n_keys)
    prev = float(rng.uniform(0, 2 * np.pi))
    for k in range(n_keys):
        choice = None
        if len(targets) and rng.random() < 0.75:  # look at a piece of furniture 1-4 m away
            rel = targets - pos[k]
            dist = np.hypot(rel[:, 0], rel[:, 1])
            turn = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - prev)))
            ok = np.flatnonzero((dist > 1.0) & (dist < 4.0) & (np.abs(turn) < (np.pi if k == 0 else np.deg2rad(45))))
            if len(ok):
                t = int(rng.choice(ok))
                choice = prev + turn[t] + rng.normal(0, 0.1)
                tilt = np.arctan2(rng.uniform(0.2, 1.2) - z[k], dist[t])
        if choice is None:  # or sweep on, toward open room
            choice, tilt = prev, rng.normal(np.deg2rad(-20), np.deg2rad(10))
            for _try in range(12):
                cand = prev + rng.normal(0, 0.4 if _try < 6 else 1.2)
                if _view_room(room, pos[k], cand) >= min_view:
                    choice = cand
                    break
        yaw[k], pitch[k] = choice, np.clip(tilt, np.deg2rad(-50), np.deg2rad(5))
        prev = choice
    roll = rng.normal(0, np.deg2rad(3), n_keys)
    keys = np.column_stack([pos, z, yaw, pitch, roll])
    smooth = _bspline(keys, per)[:n_frames]
    # hand tremor: a finer spline (0.2 s knots) of small offsets
    n_fine = int(np.ceil(n_frames / 6)) + 3
    tremor = _bspline(rng.normal(0, 1, (n_fine, 6)) * [0.002, 0.002, 0.002, 0.005, 0.005, 0.005], 6)[:n_frames]
    smooth = smooth + tremor
    poses = np.tile(np.eye(4), (n_frames, 1, 1))
    poses[:, :3, :3] = look_rotation(smooth[:, 3], smooth[:, 4], smooth[:, 5])
    poses[:, :3, 3] = smooth[:, :3]
    return poses
