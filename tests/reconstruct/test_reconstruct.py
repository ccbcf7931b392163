"""`mvdesc.reconstruct.reconstruct` on a tiny simulated scene: every fragment placed near its
true pose, the outputs agree with each other, the same bits for 1 and 2 workers, a rerun
resumes, other settings are refused, planted wrong edges are pruned."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mvdesc.errors import InputError
from mvdesc.reconstruct import ReconstructOptions, read_trajectory, reconstruct
from mvdesc.registration import rotation_error_deg, translation_error

KEYPOINTS = 200  # the baseline fixture's count (conftest.py)


def _errors(poses, truth):
    return {k: (translation_error(p, truth[k]), rotation_error_deg(p, truth[k])) for k, p in poses.items()}


def test_every_fragment_placed_near_the_truth(baseline, truth):
    result, out, _ = baseline
    assert sorted(result.poses) == [0, 1, 2, 3] and result.unplaced == {}
    for k, (m, deg) in _errors(result.poses, truth).items():
        assert m < 0.02 and deg < 1.0, (k, m, deg)
    np.testing.assert_array_equal(result.poses[0], np.eye(4))


def test_outputs_agree(baseline):
    result, out, _ = baseline
    written = read_trajectory(out / "trajectory.log")
    assert sorted(written) == sorted(result.poses)
    for k, p in result.poses.items():
        np.testing.assert_allclose(written[k], p, rtol=1e-9, atol=1e-12)
    assert (out / "trajectory.log").read_text().splitlines()[0].split() == ["0", "0", "4"]
    edges = json.loads((out / "edges.json").read_text())
    assert [(e["i"], e["j"]) for e in edges] == [(i, j) for i in range(4) for j in range(i + 1, 4)]
    assert all(e["kind"] == "loop" for e in edges)
    assert all((e["kept"] is None) == (not e["success"]) for e in edges)
    summary = json.loads((out / "reconstruction.json").read_text())
    c = summary["counts"]
    assert c["pairs"] == 6 and c["kept"] + c["pruned"] == c["edges_in_graph"] == sum(e["success"] for e in edges)
    assert summary["placed"] == [0, 1, 2, 3] and all(f["keypoints"] == KEYPOINTS for f in summary["fragments"])
    from mvdesc.io import read_cloud

    merged = read_cloud(out / "merged.ply")
    assert len(merged) > 1000 and (out / "topdown.png").read_bytes()[:4] == b"\x89PNG"


def test_two_workers_give_the_same_bits(baseline, scene, tmp_path):
    _, out1, _ = baseline
    out2 = tmp_path / "w2"
    reconstruct(scene, out2, ReconstructOptions(num_keypoints=KEYPOINTS), workers=2)  # describes again, in 2 processes
    assert (out2 / "trajectory.log").read_bytes() == (out1 / "trajectory.log").read_bytes()
    assert (out2 / "edges.json").read_bytes() == (out1 / "edges.json").read_bytes()


def test_rerun_resumes_and_other_settings_are_refused(baseline, scene):
    _, out, cache = baseline
    before = (out / "trajectory.log").read_bytes()
    again = reconstruct(scene, out, ReconstructOptions(num_keypoints=KEYPOINTS), workers=1, cache_dir=cache)
    c = again.summary["counts"]
    assert c["described"] == 0 and c["pairs_registered"] == 0 and c["pairs_resumed"] == 6
    assert (out / "trajectory.log").read_bytes() == before
    with pytest.raises(InputError) as err:
        reconstruct(scene, out, ReconstructOptions(num_keypoints=KEYPOINTS - 50), workers=1, cache_dir=cache)
    assert err.value.code == "out_settings_differ" and "num_keypoints" in err.value.message
    assert (out / "trajectory.log").read_bytes() == before


def test_planted_wrong_edges_are_pruned(baseline, scene, truth, tmp_path):
    """Two wrong loop closures that agree with each other (both put fragment 3 30 degrees and
    40 cm away), each as strong as a right edge: the optimisation prunes both and the poses hold."""
    from mvdesc.io import read_cloud
    from mvdesc.ops.sampling import voxel_centroids
    from mvdesc.reconstruct.posegraph import information

    _, _, cache = baseline
    a = np.radians(30.0)
    wrong = np.eye(4)
    wrong[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    wrong[:3, 3] = [0.4, 0.0, 0.1]
    moved3 = truth[3] @ wrong
    samples = {k: voxel_centroids(read_cloud(scene / f"cloud_bin_{k}.ply").points, 0.025) for k in (0, 1, 3)}
    extra = []
    for i in (0, 1):
        right = np.linalg.inv(truth[i]) @ truth[3]
        extra.append((i, 3, np.linalg.inv(truth[i]) @ moved3, information(samples[3], samples[i], right, 0.035)))
    result = reconstruct(scene, tmp_path / "planted", ReconstructOptions(num_keypoints=KEYPOINTS), workers=1,
                         cache_dir=cache, extra_edges=extra)
    planted = [e for e in result.edges if e["kind"] == "planted"]
    assert len(planted) == 2 and all(e["kept"] is False for e in planted), planted
    assert sorted(result.poses) == [0, 1, 2, 3]
    for k, (m, deg) in _errors(result.poses, truth).items():
        assert m < 0.02 and deg < 1.0, (k, m, deg)
