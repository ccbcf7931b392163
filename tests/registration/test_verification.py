"""Hypotheses scored on the clouds (RansacOptions.verify) and the ambiguity test of the success rule
(SuccessRule.max_ambiguity), on planted rooms: a box room symmetric under a half turn about the
sensor, and the same room with a pillar off the centre (which a half turn moves into space the
sensor saw empty)."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.errors import InputError
from mvdesc.registration import REASONS, IcpOptions, RansacOptions, SuccessRule, register, rotation_error_deg, rule_check

HALF_TURN = np.diag([-1.0, -1.0, 1.0, 1.0])  # about the z axis through the sensor


def _face_grid(lo, hi, step):
    """Points on the six faces of the axis-aligned box [lo, hi] (3,), ``step`` metres apart."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    out = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        gu = np.arange(lo[u], hi[u] + 1e-9, step)
        gv = np.arange(lo[v], hi[v] + 1e-9, step)
        uu, vv = np.meshgrid(gu, gv, indexing="ij")
        for side in (lo[axis], hi[axis]):
            p = np.zeros((uu.size, 3))
            p[:, axis], p[:, u], p[:, v] = side, uu.ravel(), vv.ravel()
            out.append(p)
    return np.concatenate(out)


def room(block: bool) -> np.ndarray:
    """A 3 x 3 x 2.4 m box room around the sensor (the origin), with symmetric shelves; with
    ``block`` also a floor-to-ceiling pillar off the centre."""
    pts = [_face_grid((-1.5, -1.5, -1.2), (1.5, 1.5, 1.2), 0.04)]
    shelf = _face_grid((0.6, -1.5, -0.2), (1.2, -1.2, 0.2), 0.04)
    pts += [shelf, shelf * [-1, -1, 1]]
    if block:
        pts.append(_face_grid((0.15, 0.15, -1.2), (1.25, 1.25, 1.2), 0.04))
    return np.concatenate(pts)


def planted(cloud: np.ndarray, right: int, wrong: int, seed: int = 3):
    """Keypoints and descriptors of the pair (cloud, cloud) (the true pose: the identity): ``right``
    source keypoints whose target twin is the same point, ``wrong`` whose nearest target descriptor
    is the half-turned point (a consistent wrong consensus), and 150 unrelated keypoints each side."""
    g = np.random.default_rng(seed)
    idx = g.choice(len(cloud), right + wrong + 300, replace=False)
    a, b = cloud[idx[:right]], cloud[idx[right:right + wrong]]
    src = np.concatenate([a, b, cloud[idx[-300:-150]]])
    tgt = np.concatenate([a, b @ HALF_TURN[:3, :3].T, cloud[idx[-150:]]])
    d = g.normal(size=(len(src), 32)).astype(np.float32)
    dt = d + g.normal(scale=0.01, size=d.shape).astype(np.float32)
    dt[-150:] = g.normal(size=(150, 32))
    return src, tgt, d, dt


def run(cloud, src, tgt, d, dt, verify: int, rule: SuccessRule | None = SuccessRule()):
    return register(src, tgt, d, dt, RansacOptions(verify=verify), IcpOptions(), source_cloud=cloud, target_cloud=cloud,
                    rule=rule)


@pytest.fixture(scope="module")
def symmetric():
    cloud = room(block=False)
    return (cloud, *planted(cloud, right=40, wrong=40))


def test_symmetric_room_is_ambiguous_not_success(symmetric):
    # two consensus sets the clouds support alike: neither is reported found
    reg = run(*symmetric, verify=8, rule=SuccessRule(max_ambiguity=0.9))
    assert not reg.success and reg.reason == "ambiguous_symmetry"
    amb = reg.evidence["ambiguity"]
    assert amb["ratio"] > 0.95 and abs(amb["rotation_deg"] - 180) < 5
    assert "ambiguous_symmetry" in REASONS
    # without the ambiguity test, the same pair is a success (of one of the two poses)
    assert run(*symmetric, verify=8, rule=SuccessRule(max_ambiguity=None)).success
    # the default path: the same verdict
    default = register(*symmetric[1:], source_cloud=symmetric[0], target_cloud=symmetric[0], icp=IcpOptions())
    assert not default.success and default.reason == "ambiguous_symmetry"


def test_asymmetric_room_verification_picks_the_pose_the_clouds_support():
    # the wrong consensus has more keypoint support; the block it moves into free space gives it away
    cloud = room(block=True)
    case = (cloud, *planted(cloud, right=30, wrong=45))
    alone = run(*case, verify=1)
    assert rotation_error_deg(alone.estimate_fit.transformation, np.eye(4)) > 170  # the estimator's best is the wrong one
    reg = run(*case, verify=8, rule=SuccessRule(max_ambiguity=0.9, min_promoted_support=20))
    assert reg.success, reg.message
    assert rotation_error_deg(reg.transformation, np.eye(4)) < 1.0
    ver = reg.extra["estimator"]["verification"]
    chosen = ver["chosen"]
    assert chosen > 0 and ver["hypotheses"][chosen]["passes"] and 20 <= ver["hypotheses"][chosen]["support"] < 50
    # the same hypothesis below the promotion guard (the default's count) is not chosen: the best is kept and judged
    guarded = run(*case, verify=8, rule=SuccessRule(max_ambiguity=0.9, min_promoted_support=50))
    gver = guarded.extra["estimator"]["verification"]
    assert gver["chosen"] == 0 and gver["hypotheses"][chosen]["passes"]
    assert rotation_error_deg(guarded.estimate_fit.transformation, np.eye(4)) > 170
    assert not guarded.success


def test_verification_is_deterministic(symmetric):
    a = run(*symmetric, verify=8, rule=None)
    b = run(*symmetric, verify=8, rule=None)
    np.testing.assert_allclose(a.transformation, b.transformation, rtol=0, atol=1e-7)  # ICP's threaded sums: last bits only
    assert a.extra["estimator"]["verification"] == b.extra["estimator"]["verification"]


def test_options_and_reasons():
    with pytest.raises(InputError):
        RansacOptions(verify=0)
    with pytest.raises(InputError):
        SuccessRule(max_ambiguity=0.0)
    for bad in (0, 2.5, True):
        with pytest.raises(InputError):
            SuccessRule(min_promoted_support=bad)
    ev = {"inliers": 30, "correspondences": 100, "sample": 20, "chance_inliers": 0.5, "overlap": 0.5, "free_space": 0.0,
          "refinement": None, "ambiguity": {"ratio": 0.95, "rotation_deg": 180.0, "translation_m": 0.0}}
    assert rule_check(SuccessRule(max_ambiguity=0.9), ev)[0] == "ambiguous_symmetry"
    assert rule_check(SuccessRule(max_ambiguity=0.99), ev) is None
    assert rule_check(SuccessRule(max_ambiguity=None), ev) is None  # not asked
    assert rule_check(SuccessRule(), {**ev, "ambiguity": {**ev["ambiguity"], "ratio": 1.0}})[0] == "ambiguous_symmetry"
    assert rule_check(SuccessRule(), {**ev, "ambiguity": None}) is None
    assert rule_check(SuccessRule(max_ambiguity=0.9), {**ev, "overlap": 0.01})[0] == "insufficient_evidence"
