"""The held-out low-overlap benchmark's pure parts (benchmarks.lowoverlap)."""

from __future__ import annotations

import pytest

from benchmarks.lowoverlap import judge, low_overlap_pairs, parse_setting, summarise
from mvdesc.errors import InputError


def test_parse_setting_fields_go_where_they_belong():
    s = parse_setting("sc2/both/k1=40/k2=25/seed_ratio=0.3/min_inliers=5@2500")
    assert (s.name, s.keypoints) == ("sc2/both/k1=40/k2=25/seed_ratio=0.3/min_inliers=5@2500", 2500)
    o = s.options
    assert (o.estimator, o.candidates, o.sc2.k1, o.sc2.k2, o.sc2.seed_ratio, o.min_inliers) == ("sc2", "both", 40, 25, 0.3, 5)
    assert isinstance(o.sc2.k1, int) and o.seed == 0
    # distance is both SC2's and the registration's: SC2's under SC2, the registration's under RANSAC
    assert parse_setting("sc2/both/distance=0.08").options.sc2.distance == 0.08
    r = parse_setting("ransac/mutual/distance=0.08").options
    assert r.distance == 0.08 and r.sc2.distance == 0.10
    assert parse_setting("ransac/mutual").keypoints is None


def test_parse_setting_rule_fields():
    from mvdesc.registration import SuccessRule

    assert parse_setting("sc2/both").rule == SuccessRule()
    s = parse_setting("sc2/both/verify=8/rule.min_promoted_support=none/rule.max_ambiguity=0.8")
    assert s.options.verify == 8 and s.rule == SuccessRule(min_promoted_support=None, max_ambiguity=0.8)
    r = parse_setting("sc2/both/rule.min_promoted_support=30").rule.min_promoted_support
    assert r == 30 and isinstance(r, int)


@pytest.mark.parametrize("spec", ["sc2", "sc2/both/k9=3", "sc2/both/k1", "sc2/both@0", "sc2/both/k1=x",
                                  "sc2/both/threads=true", "sc2/both/rule.nope=1", "sc2/both/rule.max_ambiguity=x"])
def test_parse_setting_rejects_what_it_cannot_honour(spec):
    with pytest.raises(ValueError):
        parse_setting(spec)


def test_parse_setting_keeps_the_library_checks():
    with pytest.raises(InputError):
        parse_setting("sc2/topk")  # an unknown candidate kind
    with pytest.raises(InputError):
        parse_setting("sc2/both/k1=10/k2=20")  # k2 > k1
    with pytest.raises(InputError):
        parse_setting("sc2/both/rule.max_ambiguity=-1")


def test_low_overlap_pairs_half_open_and_known_only():
    overlaps = {(0, 1): 0.1, (0, 2): 0.3, (1, 2): 0.2999, (2, 3): 0.05}
    assert low_overlap_pairs(overlaps, [(1, 2), (0, 2), (0, 1), (2, 3), (3, 4)], 0.1, 0.3) == [(0, 1, 0.1), (1, 2, 0.2999)]


def test_judge_and_summarise():
    rows = [judge(True, (1.0, 0.05)), judge(True, (20.0, 0.05)), judge(False, (2.0, 0.1)), judge(False, None, consensus=False),
            judge(False, (3.0, 0.29), consensus=False)]
    assert [r["success"] for r in rows] == [True, False, False, False, False]
    assert [r["right_rejected"] for r in rows] == [False, False, True, False, True]
    assert [r["rule_rejected"] for r in rows] == [False, False, True, False, False]
    for r, c in zip(rows, (100, 200, 300, 400, 500)):
        r.update(candidates=c, seconds=c / 100, estimator_s=0.1)
    s = summarise(rows)
    assert (s["pairs"], s["recall %"], s["right poses %"], s["wrong reported"], s["right rejected"], s["by the rule"]) == (5, 20.0, 60.0, 1, 2, 1)
    assert s["right rejected %"] == pytest.approx(66.67) and s["candidates p50"] == 300 and s["s/pair p50"] == 3.0
    with pytest.raises(ValueError):
        judge(True, (1.0, 0.0), consensus=False)
    with pytest.raises(ValueError):
        summarise([])
