"""The ahead-of-time compiled kernels (mvdesc._native, mvdesc/csrc/kernels.c) against their numba
twins, bit for bit, on the inputs the default path gives them and on the edge cases; and the
reason they exist: a register or describe process that never imports numba.

The numpy definitions are held to the compiled path by the tests beside them (ops/test_sampling.py,
registration/test_sc2.py, render/test_culling.py), which run these kernels wherever they are built."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from mvdesc import _native, _numba

pytestmark = [
    pytest.mark.skipif(not _native.available(), reason=f"compiled kernels unavailable: {_native.error()}"),
    pytest.mark.skipif(not _numba.available(), reason=f"numba unavailable: {_numba.error()}"),
]


def _cloud(n: int, seed: int, dtype=np.float32) -> np.ndarray:
    """A noisy room-sized surface patch plus scattered points, metres."""
    g = np.random.default_rng(seed)
    u = g.uniform(-1.5, 1.5, (n, 2))
    z = 0.3 * np.sin(2.0 * u[:, 0]) * np.cos(1.5 * u[:, 1]) + g.normal(scale=0.003, size=n)
    pts = np.column_stack([u, z + 2.0])
    pts[: n // 20] = g.uniform(-2, 2, (n // 20, 3))
    return pts.astype(dtype)


# ------------------------------------------------------------------ sampling

@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("voxel", [0.025, 0.3, 1e-4])
def test_voxel_keys_and_cells(dtype, voxel):
    from mvdesc.ops.sampling import voxel_keys_reference
    from mvdesc.ops.sampling_kernels import dense_cells, voxel_keys

    pts = _cloud(5000, 1, dtype) - 0.7  # negative coordinates too
    keys, span = _native.voxel_keys(pts, voxel)
    want_keys, want_span = voxel_keys(pts, voxel)
    assert np.array_equal(span, want_span) and span[0] > 0
    assert np.array_equal(keys, want_keys)
    assert np.array_equal(keys, voxel_keys_reference(pts, voxel))
    cells = int(span.prod())
    if cells <= 50_000_000:
        inverse, counts = _native.dense_cells(keys, cells)
        want_inverse, want_counts = dense_cells(keys, cells)
        assert np.array_equal(inverse, want_inverse) and np.array_equal(counts, want_counts)
        assert counts.sum() == len(pts)


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e300])
def test_voxel_keys_out_of_range(bad):
    """A cell index beyond exact float64 integers (or not a number) is refused, as numpy refuses it."""
    pts = _cloud(100, 2, np.float64)
    pts[37, 1] = bad
    assert _native.voxel_keys(pts, 0.025)[1][0] == -1


def test_voxel_keys_span_too_large():
    pts = np.array([[0.0, 0.0, 0.0], [1e6, 1e6, 1e6]])
    _, span = _native.voxel_keys(pts, 1e-4)
    assert span[0] == -1
    from mvdesc.ops.sampling_kernels import voxel_keys

    assert voxel_keys(pts, 1e-4)[1][0] == -1


def test_dense_cells_refuses_keys_outside_the_grid():
    with pytest.raises(ValueError):
        _native.dense_cells(np.array([0, 5]), 5)


# ------------------------------------------------------------------ radii

@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_nearest_other(dtype):
    from mvdesc.ops.radii import _OBLIQUE, nearest_other_distance_reference
    from mvdesc.ops.radii_kernels import nearest_other, project

    pts = _cloud(4000, 3, dtype)
    pts[10] = pts[11]  # a duplicate: distance 0
    key = _native.project(pts, _OBLIQUE)
    assert np.array_equal(key, project(pts, _OBLIQUE))
    order = np.argsort(key)
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    q = np.random.default_rng(0).choice(len(pts), 300, replace=False)
    q[0] = 10
    got = _native.nearest_other(pts, key, order, rank[q])
    assert np.array_equal(got, nearest_other(pts, key, order, rank[q]))
    assert got[0] == 0.0
    np.testing.assert_allclose(got, nearest_other_distance_reference(pts, q), rtol=1e-12, atol=0)


# ------------------------------------------------------------------ SC2

def _correspondences(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    g = np.random.default_rng(seed)
    src = g.uniform(-2, 2, (n, 3)).astype(np.float32)
    tgt = g.uniform(-2, 2, (n, 3)).astype(np.float32)
    right = n // 5
    c, s = np.cos(0.4), np.sin(0.4)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    tgt[:right] = src[:right] @ rot.T + np.float32([0.3, -0.2, 0.1]) + g.normal(scale=0.005, size=(right, 3)).astype(np.float32)
    return src, tgt


@pytest.mark.parametrize("n", [1, 3, 63, 64, 65, 200, 777])
def test_sc2_kernels(n):
    from mvdesc.registration import sc2_kernels as nb

    src, tgt = _correspondences(n, n)
    bits = _native.compatibility_bits(src, tgt, np.float32(0.1))
    assert np.array_equal(bits, nb.compatibility_bits(src, tgt, np.float32(0.1)))
    for dtype in (np.uint16, np.uint32):
        got, want = np.zeros((n, n), dtype), np.zeros((n, n), dtype)
        _native.second_order_counts(bits, n, got)
        nb.second_order_counts(bits, n, want)
        assert np.array_equal(got, want)
        v = np.random.default_rng(n).random(n)
        assert np.array_equal(_native.symmetric_matvec(got, n, v), nb.symmetric_matvec(want, n, v))
    counts = got.astype(np.float32)
    seeds = np.arange(0, n, 7, dtype=np.int64)
    for k in {1, min(5, n), min(30, n)}:
        assert np.array_equal(_native.top_rows(counts[seeds], seeds, k), nb.top_rows(counts[seeds], seeds, k))
    g = np.random.default_rng(1)
    rot = g.normal(size=(9, 3, 3)).astype(np.float32)
    trans = g.normal(size=(9, 3)).astype(np.float32)
    assert np.array_equal(_native.hypothesis_support(rot, trans, src, tgt, np.float32(0.1)),
                          nb.hypothesis_support(rot, trans, src, tgt, np.float32(0.1)))


def test_top_rows_ties_and_nan():
    """Ties go to the lower column; a NaN never enters (it is not above anything), as in numba."""
    from mvdesc.registration import sc2_kernels as nb

    rows = np.array([[3, 1, 3, np.nan, 3, 2, 5, 5], [0, 0, 0, 0, 0, 0, 0, 0]], np.float32)
    first = np.array([2, 7])
    for k in (1, 3, 6, 8):
        assert np.array_equal(_native.top_rows(rows, first, k), nb.top_rows(rows, first, k))


def test_sc2_estimate_same_bits_either_way(monkeypatch):
    """The whole estimate through these kernels and through numba's: the same pose, bit for bit."""
    from mvdesc.registration import Sc2Options, sc2
    from mvdesc.registration import sc2_kernels as nb

    src, tgt = _correspondences(600, 5)
    corr = np.stack([np.arange(600), np.arange(600)], axis=1)
    pose, info = sc2.sc2_estimate(src, tgt, corr, Sc2Options(), alternatives=4)
    monkeypatch.setattr(sc2, "_kernels", lambda: nb)
    pose_nb, info_nb = sc2.sc2_estimate(src, tgt, corr, Sc2Options(), alternatives=4)
    assert np.array_equal(pose, pose_nb)
    assert [a["support"] for a in info["alternatives"]] == [a["support"] for a in info_nb["alternatives"]]


# ------------------------------------------------------------------ the culled renderer

def _render_inputs(seed: int, views: int = 40, image_size: int = 32):
    """A cloud's culling index, (views, 4, 4) float32 cameras looking at its points from 8
    directions at 0.3-1.2 m, and the kernel's constants."""
    from mvdesc.render.cameras import perspective_matrix
    from mvdesc.render.culling import build_index
    from mvdesc.render.numpy_cameras import camera_matrices, eye_positions
    from mvdesc.render.zbuffer import pixel_centres_np, render_consts

    pts = _cloud(20000, seed)
    g = np.random.default_rng(seed)
    radii = g.uniform(0.002, 0.05, len(pts)).astype(np.float32)  # quad, small and large discs
    radii[:100] = 0.0  # below the draw threshold
    index = build_index(pts, radii)
    phi, theta = g.uniform(0.2, 1.4, 8), g.uniform(0, 2 * np.pi, 8)
    eye = eye_positions(g.uniform(0.3, 1.2, 8).astype(np.float32), np.sin(phi).astype(np.float32),
                        np.cos(phi).astype(np.float32), np.sin(theta).astype(np.float32), np.cos(theta).astype(np.float32))
    centres = pts[g.choice(len(pts), max(1, views // 8))]
    normals = np.tile(np.float32([0, 0, 1]), (len(centres), 1))
    proj = perspective_matrix(40.0, 0.1, 6.0).numpy()
    mvp = np.ascontiguousarray(camera_matrices(centres, normals, eye, np.float32([0, 1, 0]), proj).reshape(-1, 4, 4),
                               dtype=np.float32)
    return index, mvp, render_consts(0.1, 6.0, np.tan(np.radians(20.0)), np.float32), pixel_centres_np(image_size)


def _render_with(kernel, index, mvp, consts, centres):
    s = len(centres)
    zbuf = np.ones((len(mvp), s, s), np.float32)
    images = np.empty_like(zbuf)
    visited = np.zeros((len(mvp), 2), np.int64)
    xs, ys, zs = index.xyz
    kernel(xs, ys, zs, index.radii, index.start, index.lo, index.hi, index.rmax, mvp, consts, centres, zbuf, images,
           visited)
    return images, visited


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("image_size", [32, 64])
def test_render_culled_same_images_as_numba(seed, image_size):
    from mvdesc.render.compiled import _render_culled_kernel

    index, mvp, consts, centres = _render_inputs(seed, 40, image_size)
    images, visited = _render_with(_native.render_culled, index, mvp, consts, centres)
    want, want_visited = _render_with(_render_culled_kernel, index, mvp, consts, centres)
    assert (images > 0).mean() > 0.05  # the views show something
    assert np.array_equal(images, want)
    assert np.array_equal(visited[:, 0], want_visited[:, 0])  # cells in the frustum: no order involved
    assert (visited[:, 1] <= visited[:, 0]).all()


def test_render_culled_threads_do_not_change_the_images():
    index, mvp, consts, centres = _render_inputs(3, 64)
    before = _native.set_num_threads(1)
    try:
        one, _ = _render_with(_native.render_culled, index, mvp, consts, centres)
        _native.set_num_threads(3)
        three, _ = _render_with(_native.render_culled, index, mvp, consts, centres)
    finally:
        _native.set_num_threads(before)
    assert np.array_equal(one, three)


def test_render_culled_refuses_float64():
    index, mvp, consts, centres = _render_inputs(0, 8)
    with pytest.raises(TypeError):
        _render_with(_native.render_culled, index, mvp.astype(np.float64), consts, centres)


def test_set_num_threads_checks_its_argument():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError):
            _native.set_num_threads(bad)


# ------------------------------------------------------------------ processes

def test_twins_are_these_kernels_else_the_numba_module(monkeypatch):
    """One rule picks C or numba for every caller, under the same names."""
    from mvdesc.ops import radii, sampling
    from mvdesc.registration import sc2

    for caller in (sampling, radii, sc2):
        assert _native.twins(caller._numba_kernels) is _native
    monkeypatch.setattr(_native, "available", lambda: False)
    for caller, module, names in (
            (sampling, "mvdesc.ops.sampling_kernels", ("voxel_keys", "dense_cells")),
            (radii, "mvdesc.ops.radii_kernels", ("project", "nearest_other")),
            (sc2, "mvdesc.registration.sc2_kernels", ("compatibility_bits", "second_order_counts", "symmetric_matvec",
                                                      "top_rows", "hypothesis_support"))):
        twins = _native.twins(caller._numba_kernels)
        assert twins.__name__ == module
        for name in names:  # each numba kernel has its C twin's name here
            assert hasattr(twins, name) and hasattr(_native, name), name


def test_turned_off_by_environment():
    code = "from mvdesc import _native; print(_native.available(), _native.error())"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MVDESC_NATIVE": "0"})
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "False turned off (MVDESC_NATIVE=0)"


def test_register_process_never_imports_numba_or_scipy(tmp_path, tiny_checkpoint):
    """What the kernels are for: a describe and a registration (sampling, normals, the culled
    renderer, SC2, verification, ICP) in a fresh process on the torch-free path the CLI and the
    service take import neither numba nor scipy (the fixed-radius grid search stands in for its
    k-d trees), and give the bits the numba kernels and the trees give (MVDESC_NATIVE=0): the
    descriptors, the estimator's pose, the evidence and the refined pose."""
    import json

    g = np.random.default_rng(0)
    cloud = _cloud(6000, 7, np.float64)
    np.save(tmp_path / "a.npy", cloud)
    c, s = np.cos(0.3), np.sin(0.3)
    moved = cloud @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.2, 0.1, 0.0] + g.normal(scale=0.002, size=cloud.shape)
    np.save(tmp_path / "b.npy", moved)
    code = ("import sys, json, numpy as np; from mvdesc.model_file import read_model_file; "
            "from mvdesc.pipeline import register_clouds; from mvdesc.inference import describe; "
            "a, b = np.load(sys.argv[2]), np.load(sys.argv[3]); m = read_model_file(sys.argv[1]); "
            "d = describe(a, np.arange(0, 6000, 150), m, progress=False); "
            "r, _, _ = register_clouds(a, b, m, num_keypoints=200); np.save(sys.argv[4], d); "
            "print(json.dumps({'numba': 'numba' in sys.modules, 'scipy': 'scipy' in sys.modules, "
            "'estimate': r.stages()['estimator'], 'reason': r.reason, 'success': r.success, 'evidence': r.evidence, "
            "'verification': r.extra['estimator'].get('verification'), 'pose': r.transformation.tolist()}, default=str))")
    out = {}
    # the first run exports the checkpoint's network for the torch-free engine (torch, and with
    # it numba, are imported for that once); the runs after it are what a user's runs are
    for run, native in (("export", "1"), ("1", "1"), ("0", "0")):
        res = subprocess.run([sys.executable, "-c", code, str(tiny_checkpoint), str(tmp_path / "b.npy"), str(tmp_path / "a.npy"),
                              str(tmp_path / f"d{run}.npy")], capture_output=True, text=True, timeout=600,
                             env={**os.environ, "MVDESC_NATIVE": native})
        assert res.returncode == 0, res.stderr[-3000:]
        out[run] = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["1"]["numba"] is False and out["0"]["numba"] is True
    assert out["1"]["scipy"] is False and out["0"]["scipy"] is True
    assert out["1"]["verification"]["hypotheses"]  # the cloud tests ran (overlap, free space)
    for key in ("estimate", "reason", "evidence", "verification", "pose"):
        assert out["1"][key] == out["0"][key], key
    assert np.array_equal(np.load(tmp_path / "d1.npy"), np.load(tmp_path / "d0.npy"))
