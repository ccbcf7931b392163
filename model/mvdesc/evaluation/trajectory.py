"""How far a reconstruction's trajectory and its pose-graph edges are from a reference.

A trajectory is ``{k: P_k}``, each ``P_k`` a (4, 4) rigid pose mapping fragment k into fragment 0's
frame (a ``trajectory.log``: :func:`mvdesc.reconstruct.read_trajectory`). Both trajectories are anchored at
fragment 0, so they are compared as they are, without an alignment. An edge ``i -> j`` carries
``T_ij`` with ``p_i = T_ij p_j`` (the ``gt.log`` convention); the reference's relative pose is
``P_i^-1 P_j``. Pure functions; metres and degrees.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from ..registration.pose_errors import rotation_error_deg, translation_error

# an edge whose relative pose is further than this from the reference's is wrong
WRONG_EDGE_ROTATION_DEG = 15.0
WRONG_EDGE_TRANSLATION_M = 0.30


@dataclass(frozen=True)
class TrajectoryErrors:
    """Per-fragment errors of an estimate against a reference (both in fragment 0's frame).

    ``position_m[k]``: |t_est - t_ref| of fragment k's pose (metres); ``rotation_deg[k]``: the angle
    of ``R_ref^T R_est``; the aggregates are over the fragments both hold; ``missing``: fragments the
    reference holds and the estimate does not (not placed)."""

    position_m: dict[int, float]
    rotation_deg: dict[int, float]
    position_rmse_m: float
    position_max_m: float
    rotation_rmse_deg: float
    rotation_max_deg: float
    missing: list[int] = field(default_factory=list)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["position_m"] = {str(k): v for k, v in self.position_m.items()}
        d["rotation_deg"] = {str(k): v for k, v in self.rotation_deg.items()}
        return d


@dataclass(frozen=True)
class EdgeVerdict:
    """One edge ``i -> j`` judged against the reference: its rotation (degrees) and translation
    (metres) errors, whether it is wrong, whether its registration succeeded and whether the
    optimised graph kept it (None where the edge does not say)."""

    i: int
    j: int
    success: bool
    kept: bool | None
    rotation_error_deg: float
    translation_error_m: float
    wrong: bool


def compute_relative_pose(poses: Mapping[int, np.ndarray], i: int, j: int) -> np.ndarray:
    """``T_ij = P_i^-1 P_j`` (4, 4): maps fragment j into fragment i's frame."""
    return np.linalg.inv(np.asarray(poses[i], dtype=np.float64)) @ np.asarray(poses[j], dtype=np.float64)


def compute_poses_from_world(world: Mapping[int, np.ndarray], anchor: int = 0) -> dict[int, np.ndarray]:
    """Fragment-to-world poses ``W_k`` (4, 4) turned into fragment ``anchor``'s frame: ``W_anchor^-1 W_k``."""
    base = np.linalg.inv(np.asarray(world[anchor], dtype=np.float64))
    return {k: base @ np.asarray(w, dtype=np.float64) for k, w in sorted(world.items())}


def _rms(values: list[float]) -> float:
    return float(math.sqrt(sum(v * v for v in values) / len(values))) if values else float("nan")


def compute_trajectory_errors(estimate: Mapping[int, np.ndarray], reference: Mapping[int, np.ndarray]) -> TrajectoryErrors:
    """Position and rotation error of each fragment the estimate places, RMSE and largest over them,
    and the reference's fragments it does not place. Poses: (4, 4) each, fragment k -> fragment 0."""
    common = sorted(set(estimate) & set(reference))
    pos = {k: translation_error(np.asarray(estimate[k]), np.asarray(reference[k])) for k in common}
    rot = {k: rotation_error_deg(np.asarray(estimate[k]), np.asarray(reference[k])) for k in common}
    return TrajectoryErrors(
        position_m=pos, rotation_deg=rot,
        position_rmse_m=_rms(list(pos.values())), position_max_m=max(pos.values(), default=float("nan")),
        rotation_rmse_deg=_rms(list(rot.values())), rotation_max_deg=max(rot.values(), default=float("nan")),
        missing=sorted(set(reference) - set(estimate)))


def compute_edge_verdicts(edges: Iterable[Mapping], reference: Mapping[int, np.ndarray], *,
                          max_rotation_deg: float = WRONG_EDGE_ROTATION_DEG,
                          max_translation_m: float = WRONG_EDGE_TRANSLATION_M) -> list[EdgeVerdict]:
    """Judge each edge (a mapping with ``i``, ``j``, ``pose`` (4, 4) ``T_ij``, optional ``success``
    (default True) and ``kept``) against the reference's ``P_i^-1 P_j``. An edge is wrong when its
    rotation is off by more than ``max_rotation_deg`` or its translation by more than
    ``max_translation_m``. Edges between fragments the reference does not hold, or without a pose,
    are skipped."""
    out = []
    for e in edges:
        i, j = int(e["i"]), int(e["j"])
        if i not in reference or j not in reference or e.get("pose") is None:
            continue
        pose = np.asarray(e["pose"], dtype=np.float64).reshape(4, 4)
        truth = compute_relative_pose(reference, i, j)
        rot, trans = rotation_error_deg(pose, truth), translation_error(pose, truth)
        kept = e.get("kept")
        out.append(EdgeVerdict(i=i, j=j, success=bool(e.get("success", True)), kept=None if kept is None else bool(kept),
                               rotation_error_deg=rot, translation_error_m=trans,
                               wrong=bool(rot > max_rotation_deg or trans > max_translation_m)))
    return out


def compute_edge_counts(verdicts: Iterable[EdgeVerdict]) -> dict:
    """Counts over verdicts: ``tried`` (edges with a pose), ``succeeded`` (registration succeeded:
    the edges that entered the graph), ``kept`` (the optimised graph kept them), and the wrong ones
    of each (``wrong_tried``, ``wrong_succeeded``, ``wrong_kept``), with the wrong kept edges listed
    as ``[i, j]``."""
    vs = list(verdicts)
    ok = [v for v in vs if v.success]
    kept = [v for v in ok if v.kept]
    return {
        "tried": len(vs), "wrong_tried": sum(v.wrong for v in vs),
        "succeeded": len(ok), "wrong_succeeded": sum(v.wrong for v in ok),
        "kept": len(kept), "wrong_kept": sum(v.wrong for v in kept),
        "wrong_kept_edges": [[v.i, v.j] for v in kept if v.wrong],
    }
