"""Pure parts of the held-out low-overlap benchmark (:mod:`benchmarks.heldout_lowoverlap`): which
pairs it takes, how an estimator setting is written on the command line, how one registration is
judged, and the per-setting summary.

A setting is ``estimator/candidates[/field=value...][@keypoints]``: ``sc2/both`` (``register``'s
default), ``ransac/mutual`` (the protocol's), ``sc2/both/k1=40/k2=30``, ``sc2/both@2500``. Fields
are :class:`mvdesc.registration.Sc2Options`'s for SC2 and :class:`~mvdesc.registration.RansacOptions`'
own otherwise (``distance``, in both, is SC2's under SC2); ``rule.FIELD=VALUE`` sets a field of the
success rule (:class:`~mvdesc.registration.SuccessRule`; ``none`` for None), which also steers the
choice among hypotheses: ``sc2/both/rule.min_promoted_support=none``. A bad one is an error, never ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from mvdesc.registration import RansacOptions, Sc2Options, SuccessRule

WRONG_DEG, WRONG_M = 15.0, 0.30  # a pose further off than this is wrong (the evaluation's rule without gt.info)


@dataclass(frozen=True)
class Setting:
    """One estimator setting: its name (the spec as written), the options, the keypoints per
    fragment it uses (a prefix of the described ones; None: the run's ``--keypoints``) and the
    success rule ``register`` applies (and chooses among hypotheses by)."""

    name: str
    options: RansacOptions
    keypoints: int | None = None
    rule: SuccessRule = SuccessRule()


def _number(text: str, like):
    if isinstance(like, bool):
        raise ValueError("boolean fields are not settable here")
    return int(text) if isinstance(like, int) else float(text)


def parse_setting(spec: str) -> Setting:
    """A :class:`Setting` from ``estimator/candidates[/field=value...][@keypoints]`` (seed 0)."""
    body, _, kp = spec.strip().partition("@")
    parts = [p for p in body.split("/") if p]
    if len(parts) < 2:
        raise ValueError(f"setting {spec!r}: write estimator/candidates[/field=value...][@keypoints]")
    estimator, candidates, *assigns = parts
    sc2 = {f.name: getattr(Sc2Options(), f.name) for f in fields(Sc2Options)}
    own = {f.name: getattr(RansacOptions(), f.name) for f in fields(RansacOptions) if f.name not in ("sc2", "estimator", "candidates")}
    sc2_set, own_set, rule_set = {}, {}, {}
    rule_fields = {f.name: getattr(SuccessRule(), f.name) for f in fields(SuccessRule)}
    for a in assigns:
        key, eq, value = a.partition("=")
        if eq and key.startswith("rule."):
            name = key[len("rule."):]
            if name not in rule_fields:
                raise ValueError(f"setting {spec!r}: {name!r} is not a field of SuccessRule")
            like = rule_fields[name]
            if like is None:  # a field off by default: a whole number if written as one
                like = 0 if value.lstrip("+-").isdigit() else 0.0
            rule_set[name] = None if value.lower() == "none" else _number(value, like)
            continue
        if not eq or key not in sc2 and key not in own:
            raise ValueError(f"setting {spec!r}: {a!r} is not field=value of Sc2Options or RansacOptions")
        # a field of both (distance) is SC2's under SC2, the registration's under RANSAC
        in_sc2 = key in sc2 and (estimator == "sc2" or key not in own)
        (sc2_set if in_sc2 else own_set)[key] = _number(value, (sc2 if in_sc2 else own)[key])
    opts = RansacOptions(seed=0, estimator=estimator, candidates=candidates, sc2=replace(Sc2Options(), **sc2_set), **own_set)
    keypoints = int(kp) if kp else None
    if keypoints is not None and keypoints < 1:
        raise ValueError(f"setting {spec!r}: keypoints must be at least 1")
    return Setting(spec.strip(), opts, keypoints, replace(SuccessRule(), **rule_set))


def low_overlap_pairs(overlaps: dict[tuple[int, int], float], gt_pairs, lo: float, hi: float) -> list[tuple[int, int, float]]:
    """The ground-truth pairs (i, j) whose overlap is in [lo, hi), with it, sorted; a pair with no
    overlap on record is left out (it is not known to be low-overlap)."""
    return [(i, j, overlaps[(i, j)]) for i, j in sorted(gt_pairs) if (i, j) in overlaps and lo <= overlaps[(i, j)] < hi]


def judge(reported: bool, candidate_error: tuple[float, float] | None, consensus: bool = True) -> dict:
    """One registration's outcome: ``correct`` (its candidate pose, before the success verdict, is
    within 15 degrees and 30 cm; False without a pose), ``reported`` (the path says success),
    ``success`` (reported and correct: what a user gets right), ``wrong_reported`` (reported but
    wrong), ``right_rejected`` (correct but not reported) and ``rule_rejected`` (of those, the ones
    the estimator's consensus passed, ``consensus``, and the success rule turned down)."""
    correct = candidate_error is not None and is_right(candidate_error)
    if reported and not consensus:
        raise ValueError("a registration without the estimator's consensus cannot be reported")
    return {"correct": bool(correct), "reported": bool(reported), "success": bool(reported and correct),
            "wrong_reported": bool(reported and not correct), "right_rejected": bool(correct and not reported),
            "rule_rejected": bool(correct and consensus and not reported)}


def summarise(rows: list[dict]) -> dict:
    """Per-setting figures over its pair rows (those of :func:`judge` plus ``candidates`` and
    ``seconds``, ``estimator_s``): recall (%), wrong poses reported, right poses rejected (count and
    % of the right ones), median candidates and seconds per pair (median, 90th percentile)."""
    n = len(rows)
    if not n:
        raise ValueError("no rows to summarise")
    right = sum(r["correct"] for r in rows)
    rejected = sum(r["right_rejected"] for r in rows)
    sec = np.array([r["seconds"] for r in rows])
    return {"pairs": n, "recall %": round(100 * sum(r["success"] for r in rows) / n, 2),
            "right poses %": round(100 * right / n, 2), "wrong reported": int(sum(r["wrong_reported"] for r in rows)),
            "right rejected": int(rejected), "right rejected %": round(100 * rejected / right, 2) if right else 0.0,
            "by the rule": int(sum(r["rule_rejected"] for r in rows)),
            "candidates p50": int(np.median([r["candidates"] for r in rows])),
            "s/pair p50": round(float(np.median(sec)), 3), "s/pair p90": round(float(np.percentile(sec, 90)), 3),
            "estimator s p50": round(float(np.median([r["estimator_s"] for r in rows])), 3)}


def is_right(error: tuple[float, float]) -> bool:
    """Whether a pose off by ``error`` (degrees, metres) from the truth counts as right."""
    return error[0] < WRONG_DEG and error[1] < WRONG_M


def _right(h: dict) -> bool:
    return is_right(h["error"])


def choice_grid(rows: list[dict], ks=(1, 2, 4, 8, 16)) -> list[dict]:
    """What scoring the estimator's hypotheses on the clouds would pick (rows of a run with
    ``verify`` = the largest ``ks``; ``hypotheses`` as :func:`mvdesc.registration.verification.choose`
    wrote them): per number ``k`` scored, the pairs whose choice (the first passing the cloud
    tests) is right / wrong before ICP (15 degrees, 30 cm) and passes them. A proxy: ICP and the
    rule ran only on the pose the run chose."""
    hs = [r["hypotheses"]["rows"] for r in rows if r.get("hypotheses")]
    out = []
    for k in ks:
        picks = [next((h for h in top[:k] if h["passes"]), None) for top in hs]
        out.append({"hypotheses": k, "pairs": len(hs), "chosen right, passing": sum(p is not None and _right(p) for p in picks),
                    "chosen wrong, passing": sum(p is not None and not _right(p) for p in picks)})
    return out


def _far_ratio(r: dict, deg: float, m: float) -> float:
    """The support of the best other passing hypothesis more than ``deg`` degrees or ``m`` metres
    from the chosen one, over the chosen one's (0: none)."""
    hs, c = r["hypotheses"]["rows"], r["hypotheses"]["chosen"]
    far = [h["support"] for k, h in enumerate(hs) if k != c and h["passes"] and (h["from_chosen"][0] > deg or h["from_chosen"][1] > m)]
    return max(far) / max(hs[c]["support"], 1) if far and hs[c]["passes"] else 0.0


def ambiguity_grid(rows: list[dict], thresholds=(0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
                   bounds=((15.0, 0.30), (30.0, 1.0), (45.0, 1.0), (60.0, 2.0))) -> list[dict]:
    """The ambiguity test (``SuccessRule.max_ambiguity``) on one run's rows (its own choice): per
    threshold and per bound on how far (degrees, metres) a runner-up must be from the chosen pose
    to count, the right poses reported as success it would turn down (count, % of them) and the
    wrong ones it stops."""
    base = [r for r in rows if r.get("hypotheses") and r["reported"]]
    right = sum(r["correct"] for r in base)
    out = []
    for deg, m in bounds:
        for t in thresholds:
            hit = [r for r in base if _far_ratio(r, deg, m) >= t]
            lost = sum(r["correct"] for r in hit)
            out.append({"farther than": f"{deg:g} deg / {m:g} m", "max_ambiguity": t, "reported": len(base),
                        "wrong reported": len(base) - right, "wrong stopped": len(hit) - lost, "right lost": lost,
                        "right lost %": round(100 * lost / right, 2) if right else 0.0})
    return out
