"""Hypothesis verification on the clouds: the estimator's distinct poses scored on the canonical
samples with the success rule's own measures (:mod:`~mvdesc.registration.evidence`: overlap and
free space), the first that passes the rule's cloud tests chosen (one other than the estimator's
best only with enough keypoint support of its own), and how close the runner-up comes (the
ambiguity the success rule may refuse: a room that repeats itself under a turn fits two poses alike).

A keypoint consensus counts matches; the clouds say how much of one surface lands on the other
and how much lands where the other sensor saw through. Poses (4, 4) source -> target; clouds
(N, 3) metres, canonical samples, each in its own sensor's frame.
"""

from __future__ import annotations

import numpy as np

from ..ops.neighbours import RadiusIndex
from .evidence import cloud_overlap, free_space_violation, range_image
from .options import SuccessRule
from .pose_errors import rotation_error_deg, translation_error

# Every SCORE_STRIDE-th point of the canonical samples is moved and tested per hypothesis: the
# shares it measures change by well under a point, at a fraction of the cost.
SCORE_STRIDE = 4
# A runner-up counts as another reading of the scene (SuccessRule.max_ambiguity) only this far
# (degrees, metres) from the chosen pose: a quarter or half turn, or a shift by a room's width.
AMBIGUITY_DEG = 60.0
AMBIGUITY_M = 2.0


class CloudScorer:
    """Scores poses on two canonical samples, ``source`` (N, 3) and ``target`` (M, 3): the parts
    that do not depend on the pose (trees, the sensors' range images) made once.
    ``target_tree``: a :class:`~mvdesc.ops.neighbours.RadiusIndex` of ``target`` the caller already has; ``distance``: the overlap's
    distance (m); ``sensor_origin``: each cloud's sensor in its own frame."""

    def __init__(self, source: np.ndarray, target: np.ndarray, target_tree, distance: float,
                 sensor_origin=(0.0, 0.0, 0.0), stride: int = SCORE_STRIDE) -> None:
        self.source = np.asarray(source, dtype=np.float64)
        self.target = np.asarray(target, dtype=np.float64)
        self.target_tree, self.distance, self.stride = target_tree, float(distance), int(stride)
        self.origin = np.asarray(sensor_origin, dtype=np.float64).reshape(3)
        self.source_tree = RadiusIndex(self.source) if len(self.source) else None
        self.images = (range_image(self.target, self.origin), range_image(self.source, self.origin))

    def score(self, transformation: np.ndarray) -> dict:
        """``{"overlap", "free_space"}`` of one pose: the shares of
        :func:`~mvdesc.registration.evidence.cloud_overlap` and
        :func:`~mvdesc.registration.evidence.free_space_violation` on every ``stride``-th point."""
        t = np.asarray(transformation, dtype=np.float64)
        overlap = cloud_overlap(self.source[::self.stride], self.target_tree, t, self.distance)
        free = free_space_violation(self.source, self.target, t, self.origin, target_tree=self.target_tree,
                                    source_tree=self.source_tree, images=self.images, stride=self.stride)
        return {"overlap": overlap, "free_space": free}


def passes(row: dict, rule: SuccessRule) -> bool:
    """Whether a scored pose passes ``rule``'s cloud tests (overlap, free space) before ICP."""
    return row["overlap"] >= rule.min_overlap and (rule.max_free_space is None or row["free_space"] <= rule.max_free_space)


def choose(alternatives: list[dict], scorer: CloudScorer, rule: SuccessRule) -> tuple[int, list[dict]]:
    """Score each of the estimator's distinct ``alternatives`` (``{"transformation", "support"}``,
    best by keypoint support first) and pick the first that passes ``rule``'s cloud tests
    (:func:`passes`) and, when it is not the first, :func:`promotable` (none: the first). Overlap
    alone does not rank poses: a wrong one that slides one room's floor and walls along the
    other's overlaps as much as the right one, so the keypoint consensus ranks and the clouds
    veto. -> (index, one row per alternative: ``support``, ``overlap``, ``free_space``,
    ``passes``, ``transformation`` as a list)."""
    rows = []
    for a in alternatives:
        row = {"support": int(a["support"]), **scorer.score(a["transformation"])}
        rows.append({**row, "passes": passes(row, rule), "transformation": np.asarray(a["transformation"]).tolist()})
    best = next((k for k, r in enumerate(rows) if r["passes"] and (k == 0 or promotable(r, rule))), 0)
    return best, rows


def promotable(row: dict, rule: SuccessRule) -> bool:
    """Whether a scored alternative other than the estimator's best may be chosen in its place:
    its keypoint support is at least ``rule.min_promoted_support`` (None: any). A weak consensus
    set further down the list that happens to pass the cloud tests is often a wrong pose (a turn
    that lays one room's floor and walls on the other's), so only a strong one may overrule the
    estimator's best."""
    return rule.min_promoted_support is None or row["support"] >= rule.min_promoted_support


def ambiguity(rows: list[dict], chosen: int, far_deg: float = AMBIGUITY_DEG, far_m: float = AMBIGUITY_M) -> dict | None:
    """How close the best other alternative that passes the cloud tests and lies more than
    ``far_deg`` degrees or ``far_m`` metres from the chosen pose comes: ``ratio`` = its keypoint
    support / the chosen one's (a room repeating itself under a turn gives two consensus sets
    alike), its ``rotation_deg`` / ``translation_m`` from the chosen pose, and its own
    ``overlap`` / ``free_space`` / ``support``; None when the chosen one does not pass or no
    other does. Nearer alternatives are left out: a right pose's neighbourhood holds variants a
    few tens of centimetres or degrees off that ICP takes to the same pose."""
    ta = np.array(rows[chosen]["transformation"])
    far = []
    for k, r in enumerate(rows):
        if k == chosen or not r["passes"]:
            continue
        tb = np.array(r["transformation"])
        deg, m = rotation_error_deg(tb, ta), translation_error(tb, ta)
        if deg > far_deg or m > far_m:
            far.append((k, deg, m))
    if not far or not rows[chosen]["passes"]:
        return None
    k, deg, m = max(far, key=lambda f: (rows[f[0]]["support"], -f[0]))  # most support, then the earliest
    other = rows[k]
    return {"ratio": other["support"] / max(rows[chosen]["support"], 1), "rotation_deg": deg, "translation_m": m,
            "overlap": other["overlap"], "free_space": other["free_space"], "support": other["support"]}
