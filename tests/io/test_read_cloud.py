"""Reading clouds and keypoint files (mvdesc.io): every format, the checks against each file's own header, warnings."""

from __future__ import annotations

import tempfile

import numpy as np
import open3d as o3d
import pytest

from mvdesc.errors import InputError
from mvdesc.io import as_cloud, read_cloud, read_cloud_bytes, read_keypoints
from mvdesc.ops.keypoints import check_keypoints, sample_keypoints
from mvdesc.ops.normals import estimate_normals, with_normals
from plyfiles import REPRESENTATIVE_MALFORMED, header, malformed_corpus


def write_o3d(path, points, normals=None, ascii=False):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(normals.astype(np.float64))
    assert o3d.io.write_point_cloud(str(path), pcd, write_ascii=ascii)


@pytest.mark.parametrize("name,ascii", [("c.ply", False), ("c.ply", True), ("c.pcd", False), ("c.pcd", True)])
def test_read_formats(tmp_path, scene, name, ascii):
    pts = scene[:500]
    write_o3d(tmp_path / name, pts, ascii=ascii)
    pc = read_cloud(tmp_path / name)
    assert pc.points.dtype == np.float32 and pc.points.shape == (500, 3)
    np.testing.assert_allclose(pc.points, pts, atol=1e-5)
    assert pc.normals is None


def test_file_normals_are_used_and_normalised(tmp_path, scene):
    pts = scene[:200]
    nrm = np.tile([[0.0, 0.0, -2.0]], (200, 1))
    write_o3d(tmp_path / "n.ply", pts, nrm)
    pc = with_normals(read_cloud(tmp_path / "n.ply"))
    assert pc.normals_source == "file"
    np.testing.assert_allclose(pc.normals, np.tile([[0.0, 0.0, -1.0]], (200, 1)), atol=1e-6)


def test_zero_normals_in_file_rejected(tmp_path, scene):
    nrm = np.tile([[0.0, 0.0, 1.0]], (50, 1))
    nrm[7] = 0
    write_o3d(tmp_path / "z.ply", scene[:50], nrm)
    with pytest.raises(InputError) as e:
        read_cloud(tmp_path / "z.ply")
    assert e.value.code == "normals_invalid" and "index 7" in e.value.message


def test_nan_and_inf_rejected(tmp_path):
    body = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    (tmp_path / "nan.ply").write_text(body + "0 0 0\nnan 1 1\n1 2 3\n")
    with pytest.raises(InputError) as e:
        read_cloud(tmp_path / "nan.ply")
    assert e.value.code == "cloud_nonfinite" and "index 1" in e.value.message
    with pytest.raises(InputError) as e:
        as_cloud(np.array([[0, 0, 0], [np.inf, 0, 0]], dtype=np.float32))
    assert e.value.code == "cloud_nonfinite"


def test_empty_missing_and_malformed(tmp_path):
    body = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    (tmp_path / "empty.ply").write_text(body)
    (tmp_path / "junk.ply").write_bytes(b"\x00\x01garbage")
    (tmp_path / "cloud.obj").write_text("v 0 0 0\n")
    codes = {}
    for name in ("empty.ply", "junk.ply", "nothere.ply", "cloud.obj"):
        with pytest.raises(InputError) as e:
            read_cloud(tmp_path / name)
        codes[name] = e.value.code
    # the same codes as the service gives for the same bytes (one reader)
    assert codes == {"empty.ply": "cloud_empty", "junk.ply": "cloud_not_ply",
                     "nothere.ply": "cloud_not_found", "cloud.obj": "cloud_bad_format"}
    for bad, code in ((np.zeros((0, 3)), "cloud_empty"), (np.zeros((4, 2)), "cloud_bad_shape")):
        with pytest.raises(InputError) as e:
            as_cloud(bad)
        assert e.value.code == code


def test_keypoint_files_and_validation(tmp_path):
    (tmp_path / "k.txt").write_text("3\n0\n\n7\n")
    np.save(tmp_path / "k.npy", np.array([3, 0, 7], dtype=np.int32))
    np.testing.assert_array_equal(read_keypoints(tmp_path / "k.txt"), [3, 0, 7])
    np.testing.assert_array_equal(read_keypoints(tmp_path / "k.npy"), [3, 0, 7])
    (tmp_path / "bad.txt").write_text("1\n2.5\n")
    with pytest.raises(InputError, match="bad.txt:2"):
        read_keypoints(tmp_path / "bad.txt")
    np.save(tmp_path / "f.npy", np.array([0.5, 1.0]))
    with pytest.raises(InputError) as e:
        read_keypoints(tmp_path / "f.npy")
    assert e.value.code == "keypoints_bad_dtype"
    with pytest.raises(InputError) as e:
        check_keypoints([0, 10], 10)
    assert e.value.code == "keypoint_out_of_range" and "keypoints[1] = 10" in e.value.message
    with pytest.raises(InputError) as e:
        check_keypoints([-1], 10)
    assert e.value.code == "keypoint_out_of_range"
    with pytest.raises(InputError) as e:
        check_keypoints([1, 1], 10)
    assert e.value.code == "keypoint_duplicate"
    kp = sample_keypoints(100, 30, seed=4)
    assert len(set(kp.tolist())) == 30 and np.array_equal(kp, sample_keypoints(100, 30, seed=4))
    assert len(sample_keypoints(10, 30)) == 10


@pytest.mark.parametrize("case", list(malformed_corpus(np.zeros((100, 3), np.float32))))
def test_malformed_corpus_through_the_library(tmp_path, scene, case):
    """Truncated files, lying headers, NaN/inf, garbage... are InputErrors naming the problem, the
    same from a path and from an upload's bytes (the whole corpus: the layers above run a subset)."""
    m = malformed_corpus(scene[::4])[case]
    path = tmp_path / m.filename
    path.write_bytes(m.data)
    with pytest.raises(InputError) as e:
        read_cloud(path)
    assert e.value.code == m.library_code and m.says.lower() in e.value.message.lower(), e.value.message
    assert e.value.message.startswith(str(path)) and "\n" not in e.value.message
    with pytest.raises(InputError) as e:  # the upload path: same checks, the field named instead of a path
        read_cloud_bytes(m.data, name="source", filename=m.filename, max_points=200_000)
    assert e.value.code == m.code and e.value.message.startswith("source: ")
    assert tempfile.gettempdir() not in e.value.message


def test_representative_subset_covers_every_refusal():
    """The subset the CLI and service tests run holds one case of every (status, code, library
    code) the corpus yields, so trimming them to it loses no kind of refusal."""
    corpus = malformed_corpus(np.zeros((100, 3), np.float32))
    assert set(REPRESENTATIVE_MALFORMED) <= set(corpus) and len(set(REPRESENTATIVE_MALFORMED)) == len(REPRESENTATIVE_MALFORMED)
    kinds = {(m.status, m.code, m.library_code) for m in corpus.values()}
    assert {(corpus[n].status, corpus[n].code, corpus[n].library_code) for n in REPRESENTATIVE_MALFORMED} == kinds
    assert {corpus[n].filename.rsplit(".", 1)[-1] for n in REPRESENTATIVE_MALFORMED} >= {"ply", "pcd", "xyz", "pts", "bin"}


def test_truncated_and_overdeclared_ply_are_refused(tmp_path, scene):
    """Two reported failures, on a synthetic cloud: `head -c` of a binary PLY, and a header
    declaring 30 000 vertices over 20 000."""
    pts = np.resize(scene, (20_000, 3)).astype(np.float32)
    full = header(20_000) + pts.astype("<f4").tobytes()
    (tmp_path / "t.ply").write_bytes(full[:150_000])
    (tmp_path / "lie.ply").write_bytes(header(30_000) + pts.astype("<f4").tobytes())
    for name in ("t.ply", "lie.ply"):
        with pytest.raises(InputError) as e:
            read_cloud(tmp_path / name)
        assert e.value.code == "ply_malformed" and "truncated" in e.value.message
    (tmp_path / "ok.ply").write_bytes(full)
    assert len(read_cloud(tmp_path / "ok.ply")) == 20_000


@pytest.mark.parametrize("name,kw", [("a.ply", {}), ("b.ply", {"write_ascii": True}), ("c.pcd", {}),
                                     ("d.pcd", {"write_ascii": True}), ("e.pcd", {"compressed": True}),
                                     ("f.xyz", {}), ("g.xyzn", {}), ("h.xyzrgb", {}), ("i.pts", {})])
def test_every_format_reads_the_same_points(tmp_path, scene, name, kw):
    pts = scene[::7].astype(np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.normals = o3d.utility.Vector3dVector(estimate_normals(pts))
    pcd.colors = o3d.utility.Vector3dVector(np.random.default_rng(0).random((len(pts), 3)))
    assert o3d.io.write_point_cloud(str(tmp_path / name), pcd, **kw)
    for pc in (read_cloud(tmp_path / name), read_cloud_bytes((tmp_path / name).read_bytes(), filename=name)):
        np.testing.assert_allclose(pc.points, pts, atol=1e-4)
        assert (pc.normals is not None) == (name.endswith((".ply", ".pcd", ".xyzn")))
    # without a usable name the format is told from the contents
    pc = read_cloud_bytes((tmp_path / name).read_bytes(), filename="upload")
    np.testing.assert_allclose(pc.points, pts, atol=1e-4)


def test_reader_warnings_are_returned_not_printed(tmp_path, scene):
    data = header(50, props=("x", "y", "z", "intensity")) + np.hstack([scene[:50], np.ones((50, 1))]).astype("<f4").tobytes()
    (tmp_path / "i.ply").write_bytes(data)
    pc = with_normals(read_cloud(tmp_path / "i.ply"))  # kept through normal estimation
    assert any("intensity" in w for w in pc.warnings)
    assert read_cloud_bytes(data, name="target").warnings[0].startswith("target: ")


def test_mutated_files_give_a_cloud_or_an_input_error(tmp_path, scene):
    """Truncations, flipped bytes and edited counts in every format: never another exception, and a
    cloud that is read has exactly the points its file declares (no padding, no silent drops)."""
    pts = scene[:40].astype(np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    rng = np.random.default_rng(0)
    outcomes = set()
    for name, kw in (("a.ply", {}), ("b.ply", {"write_ascii": True}), ("c.pcd", {}), ("d.pcd", {"write_ascii": True}),
                     ("e.pcd", {"compressed": True}), ("f.xyz", {}), ("g.pts", {})):
        assert o3d.io.write_point_cloud(str(tmp_path / name), pcd, **kw)
        good = (tmp_path / name).read_bytes()
        for _ in range(25):
            data = bytearray(good)
            kind = rng.integers(3)
            if kind == 0:
                data = data[: int(rng.integers(0, len(data)))]
            elif kind == 1:
                data[int(rng.integers(len(data)))] = int(rng.integers(256))
            else:
                data = bytearray(bytes(data).replace(b"40", str(int(rng.integers(0, 100))).encode(), 1))
            try:
                pc = read_cloud_bytes(bytes(data), filename=name)
            except InputError as exc:
                outcomes.add(exc.code)
                continue
            outcomes.add("ok")
            assert len(pc) == 40 or (name == "f.xyz" and len(pc) == 39), name  # a "#" comments out an .xyz line
    assert "ok" in outcomes and len(outcomes) >= 5, outcomes
