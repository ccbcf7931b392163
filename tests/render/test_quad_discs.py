"""The culled renderer's 2 x 2 path for sub-pixel discs (``QUAD_DISC``) and its in-kernel depth
conversion give the numpy renderer's images bit for bit, on the cases rounding could break:
disc edges through pixel centres, radii at the threshold, discs on the image border."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mvdesc import _numba
from mvdesc.render.constants import QUAD_DISC
from mvdesc.render.culling import build_index, render_culled_np
from mvdesc.render.numpy_raster import render_points_np
from mvdesc.render.zbuffer import pixel_centres_np, render_consts

ZN, ZF = 0.1, 6.0
TAN = math.tan(math.radians(30.0))


def _ndc_camera(dtype) -> np.ndarray:
    """One MVP with clip = (2p - 1, w = 1): a point's NDC x, y, z are (about) its coordinates."""
    m = np.array([[2, 0, 0, -1], [0, 2, 0, -1], [0, 0, 2, -1], [0, 0, 0, 1]], dtype=dtype)
    return m[None]


def _discs(size: int, dtype, rng, n: int = 3000):
    """Points (N, 3) and world radii (N,) whose screen discs have radii around ``QUAD_DISC`` pixels
    (half below, some within a hair of it) and edges within rounding of pixel centres."""
    consts = render_consts(ZN, ZF, TAN, dtype)
    centres = pixel_centres_np(size, np.float64)
    z = rng.uniform(0.2, 0.95, n)
    depth = 2 * ZN * ZF / ((ZF + ZN) - (2 * z - 1) * (ZF - ZN))
    rp = np.concatenate([rng.uniform(0.05, 1.6, n - n // 4), QUAD_DISC * (1 + rng.uniform(-1e-6, 1e-6, n // 4))])
    rn = rp / (size - 1)
    # centres: a pixel centre plus or minus the radius along one or both axes, give or take a hair
    k = rng.integers(0, size, (n, 2))
    sign = rng.choice([-1.0, 0.0, 1.0], (n, 2))
    xy = centres[k] + sign * rn[:, None] * (1 + rng.uniform(-1e-6, 1e-6, (n, 2)))
    xy[: n // 10] = rng.uniform(0, 1, (n // 10, 2))
    xy[n // 10: n // 10 + 40] = rng.choice([0.0, 1.0], (40, 2))  # on the border
    xy = np.clip(xy, 0.0, 1.0)
    pts = np.concatenate([xy, z[:, None]], axis=1).astype(dtype)
    radii = (rn * float(consts[9]) * depth).astype(dtype)
    return pts, radii


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("size", [32, 64])
def test_quad_discs_bit_identical(dtype, size):
    rng = np.random.default_rng(size)
    pts, radii = _discs(size, dtype, rng)
    mvp = _ndc_camera(dtype)
    ref = render_points_np(pts, radii, mvp, size, ZN, ZF, TAN)
    for cell_size in (None, 0.05):
        got = render_culled_np(build_index(pts, radii, dtype=dtype, cell_size=cell_size), mvp, size, ZN, ZF, TAN)
        assert got.dtype == dtype
        np.testing.assert_array_equal(got, ref)
    assert (ref > 0).mean() > 0.3


def test_quad_discs_one_at_a_time():
    """Each disc alone (no other disc hides a wrong pixel): the same pixels as the numpy renderer."""
    rng = np.random.default_rng(7)
    pts, radii = _discs(32, np.float32, rng, n=400)
    mvp = np.repeat(_ndc_camera(np.float32), 1, axis=0)
    covered = 0
    for i in range(len(pts)):
        p, r = pts[i:i + 1], radii[i:i + 1]
        ref = render_points_np(p, r, mvp, 32, ZN, ZF, TAN)
        np.testing.assert_array_equal(render_culled_np(build_index(p, r), mvp, 32, ZN, ZF, TAN), ref)
        covered += int((ref > 0).sum())
    assert covered > 200


def test_thread_count_does_not_change_the_images():
    rng = np.random.default_rng(3)
    pts, radii = _discs(32, np.float32, rng)
    # several views: the camera shifted a little each time
    mvp = np.repeat(_ndc_camera(np.float32), 12, axis=0)
    mvp[:, 0, 3] += np.linspace(-0.2, 0.2, 12, dtype=np.float32)
    index = build_index(pts, radii)
    numba = _numba.get()
    before = numba.get_num_threads()
    images = {}
    try:
        for n in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS), before}):
            numba.set_num_threads(n)
            images[n] = render_culled_np(index, mvp, 32, ZN, ZF, TAN)
    finally:
        numba.set_num_threads(before)
    one = images[1]
    for n, img in images.items():
        np.testing.assert_array_equal(img, one, err_msg=f"{n} threads")
    assert (one > 0).mean() > 0.3
