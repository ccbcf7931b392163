"""The evidence a success verdict weighs, and the verdict: keypoint support against chance, the
clouds' overlap, the free space each sensor saw, and :func:`rule_failure`.

Keypoints and clouds (N, 3) metres; correspondences (C, 2) rows (source row, target row);
transforms (4, 4) source -> target.
"""

from __future__ import annotations

import math

import numpy as np

from ..ops.neighbours import RadiusIndex
from .options import SuccessRule


def chance_inliers(src: np.ndarray, tgt: np.ndarray, corr: np.ndarray, transformation: np.ndarray,
                   distance: float) -> float:
    """How many of the correspondences would be inliers of ``transformation`` (within
    ``distance``) if each one's target were a target keypoint drawn at random: the sum over the
    correspondences of the share of target keypoints (K_t, 3) within ``distance`` of the moved
    source keypoint. Keypoints (K, 3) metres, ``corr`` (C, 2) rows (source row, target row)."""
    if len(corr) == 0 or len(tgt) == 0:
        return 0.0
    s = src[corr[:, 0]].astype(np.float64)
    moved = s @ transformation[:3, :3].T + transformation[:3, 3]
    near = RadiusIndex(tgt).count(moved, distance)
    return float(np.sum(near) / len(tgt))


def support_confidence(inliers: int, chance: float, sample: int, hypotheses: int) -> float:
    """1 - the chance that random matches support some hypothesis this well: a hypothesis fits
    its own ``sample`` (RANSAC's ransac_n) exactly, and beyond it random matches add a
    Poisson(``chance``) number of inliers; over ``hypotheses`` tries (RANSAC's iterations) the
    probability that one reaches ``inliers`` is at most ``hypotheses * P(X >= inliers - sample)``."""
    extra = inliers - sample
    if extra <= 0:
        return 0.0
    tail = poisson_tail(extra, max(chance, 1e-12))
    return float(max(0.0, 1.0 - min(1.0, hypotheses * tail)))


def poisson_tail(k: int, mean: float) -> float:
    """P(X >= ``k``) for X ~ Poisson(``mean`` > 0), ``k`` an integer: scipy.special's
    ``pdtrc(k - 1, mean)`` within 1e-12 relative for means up to 100 and 1e-10 up to 5000 (the
    rounding of ``exp`` of a large logarithm; ``tests/registration/test_evidence.py``), without
    importing scipy. From the mean up, the tail's own terms ``p(j) = e^-m m^j / j!`` are
    summed from ``j = k`` upwards (each ``m / j`` times the last); below it, one minus the head's,
    summed from ``j = k - 1`` down (each ``j / m`` times the last): both fall off geometrically, and
    the first term comes from logarithms, so a large mean neither overflows nor underflows."""
    if k <= 0:
        return 1.0
    m = float(mean)
    j = k if k >= m else k - 1
    term = math.exp(-m + j * math.log(m) - math.lgamma(j + 1))
    total = 0.0
    if k >= m:
        while term > total * 1e-17:
            total += term
            j += 1
            term *= m / j
        return min(1.0, total)
    while j >= 0 and term > total * 1e-17:
        total += term
        term *= j / m
        j -= 1
    return max(0.0, 1.0 - total)


def cloud_overlap(source: np.ndarray, target_tree, transformation: np.ndarray, distance: float) -> float:
    """Share of ``source`` (N, 3) points with a point of the target (its
    :class:`~mvdesc.ops.neighbours.RadiusIndex`) within ``distance`` (m) once moved by
    ``transformation``."""
    if len(source) == 0:
        return 0.0
    moved = np.asarray(source, dtype=np.float64) @ transformation[:3, :3].T + transformation[:3, 3]
    d = target_tree.nearest(moved, distance)
    return float(np.mean(d < distance))


# Free-space test: angular bins of the range images (degrees) and how far in front of the
# other cloud's first surface a point must lie to count (metres). A 1-degree bin spans a few cm
# at room distances, and a surface seen obliquely changes range across a bin by a few cm: the
# margin stays above both, and well below how far a wrong pose is off.
FREE_SPACE_BIN_DEG = 1.0
FREE_SPACE_MARGIN = 0.10


def _range_bins(points: np.ndarray, origin: np.ndarray, bin_deg: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Range (N,) from ``origin`` and spherical bin index (N,) of ``points`` (N, 3) metres, and
    the number of bins: azimuth about the y axis and elevation, ``bin_deg`` each."""
    d = np.asarray(points, dtype=np.float64) - origin
    r = np.linalg.norm(d, axis=1)
    w, h = int(round(360.0 / bin_deg)), int(round(180.0 / bin_deg))
    az = np.arctan2(d[:, 0], d[:, 2])
    el = np.arcsin(np.clip(d[:, 1] / np.maximum(r, 1e-12), -1.0, 1.0))
    i = np.clip(((el + np.pi / 2) / np.pi * h).astype(np.int64), 0, h - 1)
    j = np.clip(((az + np.pi) / (2 * np.pi) * w).astype(np.int64), 0, w - 1)
    return r, i * w + j, w * h


def range_image(seen: np.ndarray, origin, bin_deg: float = FREE_SPACE_BIN_DEG) -> np.ndarray:
    """The first surface the sensor at ``origin`` saw in each angular bin: (bins,) range (m) of
    the nearest point of ``seen`` (N, 3), inf where it saw none. A function of the cloud alone,
    so poses scored against the same cloud share it."""
    r_seen, b_seen, bins = _range_bins(seen, np.asarray(origin, dtype=np.float64).reshape(3), bin_deg)
    first = np.full(bins, np.inf)
    np.minimum.at(first, b_seen, r_seen)
    return first


def _in_free_space(moved: np.ndarray, seen: np.ndarray, origin: np.ndarray, bin_deg: float, margin: float,
                   seen_tree=None, first: np.ndarray | None = None) -> float:
    """Share of ``moved`` (N, 3), among those in a direction where the sensor at ``origin`` saw
    a point of ``seen`` (M, 3), that lie more than ``margin`` in front of the nearest such point
    and more than ``margin`` from every point of ``seen`` (a surface seen at a grazing angle
    moves far along the sensor's rays when a pose is a few cm off; it stays near itself).
    ``seen_tree`` / ``first``: a :class:`~mvdesc.ops.neighbours.RadiusIndex` and
    :func:`range_image` of ``seen`` when the caller has them (made here when needed)."""
    if first is None:
        first = range_image(seen, origin, bin_deg)
    r, b, _ = _range_bins(moved, origin, bin_deg)
    wall = first[b]
    hit = np.isfinite(wall) & (r > 1e-9)
    n = int(hit.sum())
    if n == 0:
        return 0.0
    front = np.flatnonzero(hit & (r < wall - margin))
    if len(front) == 0:
        return 0.0
    tree = seen_tree if seen_tree is not None else RadiusIndex(seen)
    d = tree.nearest(moved[front], margin)
    return float(np.sum(~(d <= margin)) / n)


def free_space_violation(source: np.ndarray, target: np.ndarray, transformation: np.ndarray,
                         sensor_origin=(0.0, 0.0, 0.0), bin_deg: float = FREE_SPACE_BIN_DEG,
                         margin: float = FREE_SPACE_MARGIN, target_tree=None, source_tree=None,
                         images: tuple[np.ndarray, np.ndarray] | None = None, stride: int = 1) -> float:
    """How much of one cloud ``transformation`` (source -> target, (4, 4)) puts in space the
    other's sensor saw empty: the larger, over the two directions, of the share of one cloud's
    points (moved into the other's frame) lying more than ``margin`` metres in front of the first
    surface the other's sensor saw in their direction (bins of ``bin_deg`` degrees around the
    sensor at ``sensor_origin``, each cloud in its own sensor's frame) and more than ``margin``
    from any point of it. ``source`` (N, 3) and ``target`` (M, 3) metres, canonical samples. A
    right pose leaves a few per cent (noise, and points a moving sensor saw from elsewhere); a
    wrong one puts walls and furniture in front of surfaces the other sensor saw through.
    ``target_tree`` / ``source_tree``: the clouds' :class:`~mvdesc.ops.neighbours.RadiusIndex`
    where the caller already has them;
    ``images``: their :func:`range_image` (target's, source's) at ``bin_deg``, for scoring many
    poses; ``stride``: every stride-th point of each cloud is moved and tested (1: all)."""
    t = np.asarray(transformation, dtype=np.float64)
    o = np.asarray(sensor_origin, dtype=np.float64).reshape(3)
    src = np.asarray(source, dtype=np.float64)
    tgt = np.asarray(target, dtype=np.float64)
    if len(src) == 0 or len(tgt) == 0:
        return 0.0
    first_t, first_s = images if images is not None else (None, None)
    inv = np.linalg.inv(t)
    into_target = src[::stride] @ t[:3, :3].T + t[:3, 3]
    into_source = tgt[::stride] @ inv[:3, :3].T + inv[:3, 3]
    return max(_in_free_space(into_target, tgt, o, bin_deg, margin, target_tree, first_t),
               _in_free_space(into_source, src, o, bin_deg, margin, source_tree, first_s))


def rule_failure(rule: SuccessRule, evidence: dict) -> str | None:
    """Why ``evidence`` (``Registration.evidence``) fails ``rule``, or None when it passes."""
    why = rule_check(rule, evidence)
    return None if why is None else why[1]


def rule_check(rule: SuccessRule, evidence: dict) -> tuple[str, str] | None:
    """``(reason, message)`` of the first test of ``rule`` that ``evidence`` fails, or None when it
    passes: reason ``ambiguous_symmetry`` when only the ambiguity test fails (a distinct pose the
    clouds support about as well, :mod:`~mvdesc.registration.verification`), else
    ``insufficient_evidence``."""
    why = _evidence_failure(rule, evidence)
    if why is not None:
        return "insufficient_evidence", why
    amb = evidence.get("ambiguity")
    if rule.max_ambiguity is not None and amb is not None and amb["ratio"] >= rule.max_ambiguity:
        return "ambiguous_symmetry", (
            f"another pose {amb['rotation_deg']:.0f} degrees / {100 * amb['translation_m']:.0f} cm away fits the clouds "
            f"{100 * amb['ratio']:.0f} % as well as this one (at most {100 * rule.max_ambiguity:.0f} % is allowed): "
            "the scene may repeat itself under that motion")
    return None


def _evidence_failure(rule: SuccessRule, evidence: dict) -> str | None:
    n, chance, overlap = evidence["inliers"], evidence["chance_inliers"], evidence["overlap"]
    if n < rule.min_inliers:
        return f"the transform is supported by {n} keypoint matches; at least {rule.min_inliers} are needed"
    sample = evidence["sample"]
    if rule.min_excess > 0 and n - sample < rule.min_excess * chance:
        return (f"{n} supporting matches of {evidence['correspondences']}: random matches would give about "
                f"{chance:.1f} beyond the hypothesis's own sample of {sample}, and {rule.min_excess:g}x that is needed")
    if overlap is not None and overlap < rule.min_overlap:
        return (f"the clouds overlap by {100 * overlap:.1f} % under the transform; at least "
                f"{100 * rule.min_overlap:.0f} % is needed")
    free = evidence.get("free_space")
    if rule.max_free_space is not None and free is not None and free > rule.max_free_space:
        return (f"the transform puts {100 * free:.1f} % of one cloud in space the other's sensor saw empty "
                f"(in front of its surfaces); at most {100 * rule.max_free_space:.0f} % is allowed")
    ref = evidence.get("refinement")
    if rule.checks_refinement and ref is not None and not ref["returned"]:
        if ref["inliers"] < rule.min_inliers:
            return (f"ICP on the clouds moves the transform to a pose {ref['inliers']} keypoint matches support; "
                    f"at least {rule.min_inliers} are needed")
        far_deg = rule.max_refinement_deg is not None and ref["rotation_deg"] > rule.max_refinement_deg
        far_m = rule.max_refinement_m is not None and ref["translation_m"] > rule.max_refinement_m
        if far_deg or far_m:
            return (f"the transform is {ref['rotation_deg']:.1f} degrees / {100 * ref['translation_m']:.0f} cm from "
                    f"where ICP on the clouds converges; an unrefined pose may be at most "
                    f"{_bound(rule.max_refinement_deg, 'degrees')} / {_bound(rule.max_refinement_m, 'cm', 100)} off "
                    "(refine it with ICP: the default)")
    return None


def _bound(v: float | None, unit: str, scale: float = 1.0) -> str:
    return "any" if v is None else f"{v * scale:g} {unit}"
