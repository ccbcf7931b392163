"""3DMatch-protocol metrics: those of one pair (:mod:`mvdesc.protocol` and the pose errors of
:mod:`mvdesc.registration.pose_errors`, re-exported here) and their aggregation over pairs and
scenes into the figures results.json reports. Pure functions.
"""

from __future__ import annotations

import math

import numpy as np

from ..protocol import (
    CURVE_TAU2,
    RR_THRESHOLD,
    RRE_MAX_DEG,
    RTE_MAX_M,
    TAU1,
    TAU2,
    feature_match_recall,
    inlier_ratio,
    is_registration_pair,
    match_inliers,
    recall_curve,
    registration_success,
    rotation_to_quaternion,
    transformation_error,
)
from ..registration.pose_errors import rotation_error_deg, translation_error

__all__ = [
    "CURVE_PAIR_KEYS", "CURVE_TAU2", "RRE_MAX_DEG", "RR_THRESHOLD", "RTE_MAX_M", "TAU1", "TAU2", "compute_ms_per_keypoint",
    "compute_paired_difference", "compute_sample_size", "compute_scene_mean", "compute_summary",
    "feature_match_recall", "inlier_ratio", "is_registration_pair", "match_inliers", "recall_curve",
    "registration_success", "rotation_error_deg", "rotation_to_quaternion", "transformation_error", "translation_error",
]


# ---------------------------------------------------------------------------- aggregation

# what a sample-size curve keeps of each pair row
CURVE_PAIR_KEYS = ("scene", "i", "j", "matches", "correct", "inlier_ratio", "registration_pair", "success",
                   "error_value", "rotation_error_deg", "translation_error_m")


def compute_summary(pairs: list[dict]) -> dict:
    """The aggregate of pair results (rows of :func:`mvdesc.evaluation.pairs.evaluate_pair`):
    feature-match recall at both tau2, mean inlier ratio, correct and match counts, registration
    recall over the registration pairs with gt.info, rotation / translation errors, the recall
    curve. Empty inputs give NaN (means) or None (registration figures)."""
    ratios = [p["inlier_ratio"] for p in pairs]
    reg_pairs = [p for p in pairs if p["registration_pair"] and p["success_rule"] == "gt.info"]
    good = [p for p in reg_pairs if p["success"]]
    return {
        # rotation / translation errors of the registration pairs: mean over the successful ones
        # (as Predator / GeoTransformer report RRE / RTE) and median over all of them
        "rre_deg_successful": float(np.mean([p["rotation_error_deg"] for p in good])) if good else None,
        "rte_m_successful": float(np.mean([p["translation_error_m"] for p in good])) if good else None,
        "rre_deg_median": float(np.median([p["rotation_error_deg"] for p in reg_pairs])) if reg_pairs else None,
        "rte_m_median": float(np.median([p["translation_error_m"] for p in reg_pairs])) if reg_pairs else None,
        "pairs": len(pairs),
        "fmr_0.05": feature_match_recall(ratios, 0.05),
        "fmr_0.2": feature_match_recall(ratios, 0.2),
        "inlier_ratio": float(np.mean(ratios)) if ratios else float("nan"),
        "correct": float(np.mean([p["correct"] for p in pairs])) if pairs else float("nan"),
        "matches": float(np.mean([p["matches"] for p in pairs])) if pairs else float("nan"),
        "registration_recall": float(np.mean([p["success"] for p in reg_pairs])) if reg_pairs else None,
        "registration_pairs": len(reg_pairs),
        "success_all_pairs": float(np.mean([p["success"] for p in pairs])) if pairs else float("nan"),
        "success_rules": sorted({p["success_rule"] for p in pairs}),
        "curve": recall_curve(ratios),
    }


def compute_scene_mean(per_scene: dict[str, dict]) -> dict:
    """The benchmark's average: each figure of :func:`compute_summary` averaged over the scenes
    (registration figures over the scenes that have them), pair counts summed."""
    keys = ("fmr_0.05", "fmr_0.2", "inlier_ratio", "correct", "matches", "success_all_pairs")
    out = {k: float(np.nanmean([s[k] for s in per_scene.values()])) for k in keys}
    rr = [s["registration_recall"] for s in per_scene.values() if s["registration_recall"] is not None]
    out["registration_recall"] = float(np.mean(rr)) if rr else None
    for key in ("rre_deg_successful", "rte_m_successful", "rre_deg_median", "rte_m_median"):
        vals = [s[key] for s in per_scene.values() if s.get(key) is not None]
        out[key] = float(np.mean(vals)) if vals else None
    out["registration_pairs"] = int(sum(s["registration_pairs"] for s in per_scene.values()))
    out["pairs"] = int(sum(s["pairs"] for s in per_scene.values()))
    out["curve"] = [float(v) for v in np.nanmean([s["curve"] for s in per_scene.values()], axis=0)]
    return out


def compute_ms_per_keypoint(timing: dict) -> dict:
    """Milliseconds per described keypoint of a method's summed ``timing`` (``prepare_s``,
    ``render_s``, ``network_s`` seconds over ``keypoints`` keypoints): each part and the total."""
    n = max(timing["keypoints"], 1)
    return {"prepare": 1000 * timing["prepare_s"] / n, "render": 1000 * timing["render_s"] / n,
            "network": 1000 * timing["network_s"] / n,
            "total": 1000 * sum(timing[k] for k in ("prepare_s", "render_s", "network_s")) / n}


def compute_sample_size(per_scene: dict[str, dict], pairs: list[dict]) -> dict:
    """One point of the sample-size curve: the scene average, the per-scene summaries and the
    pair rows (their :data:`CURVE_PAIR_KEYS`)."""
    return {"average": compute_scene_mean(per_scene), "scenes": per_scene,
            "pairs": [{k: r[k] for k in CURVE_PAIR_KEYS} for r in pairs]}


def compute_paired_difference(a: list[dict], b: list[dict], key: str = "inlier_ratio", *, resamples: int = 10_000,
                              confidence: float = 0.95, seed: int = 0) -> dict:
    """Two runs on the same pairs compared pair by pair: d = b[key] - a[key] for each pair (rows
    matched by ``(scene, i, j)``; booleans such as ``success`` count as 0 / 1).

    A difference of means over a few dozen pairs is within the spread of the pairs themselves more
    often than not; pairing removes the pairs' own difficulty, which dominates that spread. Returns
    the means of both runs and of d, a percentile bootstrap interval of the mean of d (``resamples``
    draws of the pairs with replacement, seeded), the counts where b is higher, lower and equal, and
    the exact two-sided sign test's p-value over the unequal pairs (1.0 when all are equal).
    Raises ValueError when the two runs do not hold the same pairs, a pair repeats, or a value is
    missing or NaN: a comparison of different pairs is not a paired one.
    """
    if not 0 < confidence < 1:
        raise ValueError("confidence must be in (0, 1)")
    if resamples < 1:
        raise ValueError("resamples must be at least 1")

    def by_pair(rows: list[dict], name: str) -> dict:
        out = {}
        for r in rows:
            ident = (r["scene"], int(r["i"]), int(r["j"]))
            if ident in out:
                raise ValueError(f"run {name} holds pair {ident} twice")
            value = r.get(key)
            if value is None or not np.isfinite(float(value)):
                raise ValueError(f"run {name}, pair {ident}: no finite {key!r}")
            out[ident] = float(value)
        return out

    va, vb = by_pair(a, "a"), by_pair(b, "b")
    if va.keys() != vb.keys():
        only_a, only_b = sorted(va.keys() - vb.keys()), sorted(vb.keys() - va.keys())
        raise ValueError(f"the runs hold different pairs: {len(only_a)} only in a (first {only_a[:3]}), "
                         f"{len(only_b)} only in b (first {only_b[:3]})")
    if not va:
        raise ValueError("no pairs to compare")
    idents = sorted(va)
    xa = np.array([va[k] for k in idents])
    xb = np.array([vb[k] for k in idents])
    d = xb - xa
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(resamples, len(d)))].mean(axis=1)
    tail = (1 - confidence) / 2
    higher, lower = int((d > 0).sum()), int((d < 0).sum())
    n = higher + lower
    # exact binomial tail at p = 1/2, both sides
    p_value = 1.0 if n == 0 else min(1.0, 2 * sum(math.comb(n, k) for k in range(min(higher, lower) + 1)) / 2 ** n)
    return {
        "key": key, "pairs": len(d),
        "mean_a": float(xa.mean()), "mean_b": float(xb.mean()), "mean_difference": float(d.mean()),
        "interval": [float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail))],
        "confidence": confidence, "resamples": resamples, "seed": seed,
        "b_higher": higher, "b_lower": lower, "equal": len(d) - n, "sign_test_p": float(p_value),
    }
