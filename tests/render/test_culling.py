"""The culled renderer must give the whole-cloud renderer's images bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import FRAGMENTS, need
from mvdesc.config import RenderConfig
from mvdesc.render import MultiViewRenderer
from mvdesc.render.cameras import perspective_matrix
from mvdesc.render.culling import build_index, render_culled
from mvdesc.render.rasterize import render_numba

ZN, ZF, S = 0.1, 6.0, 64


def _renderer() -> MultiViewRenderer:
    return MultiViewRenderer(RenderConfig()).eval()


def _both(points: np.ndarray, radii: np.ndarray, mvp: torch.Tensor, cell_size=None, dtype=torch.float32):
    r = _renderer()
    pts = torch.from_numpy(points).to(dtype)
    rad = torch.from_numpy(radii).to(dtype)
    mvp = mvp.to(dtype)
    full = render_numba(pts, rad, mvp, S, ZN, ZF, r.tan_half_fov)
    np_dtype = np.float32 if dtype == torch.float32 else np.float64
    stats = {}
    culled = render_culled(build_index(pts, rad, dtype=np_dtype, cell_size=cell_size), mvp, S, ZN, ZF, r.tan_half_fov,
                           stats)
    return full, culled, stats


def _cameras(points: np.ndarray, normals: np.ndarray, idx) -> torch.Tensor:
    r = _renderer()
    with torch.no_grad():
        return r.camera_matrices(torch.from_numpy(points[idx]), torch.from_numpy(normals[idx])).reshape(-1, 4, 4)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("cell_size", [None, 0.03, 0.4])
def test_random_clouds_bit_identical(seed, cell_size):
    rng = np.random.default_rng(seed)
    pts = (rng.standard_normal((6000, 3)) * [0.6, 0.4, 0.5]).astype(np.float32)
    nrm = rng.standard_normal((6000, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    radii = rng.uniform(0.0, 0.03, 6000).astype(np.float32)  # per-point, some below the draw threshold
    radii[:50] = 0.0
    full, culled, stats = _both(pts, radii, _cameras(pts, nrm, rng.choice(6000, 6)), cell_size)
    assert (full > 0).float().mean() > 0.05  # the views show something
    assert torch.equal(full, culled)
    assert (stats["cells_drawn"] <= stats["cells_in_frustum"]).all()
    assert stats["cells_in_frustum"].max() < stats["cells"]  # something was culled


def test_scene_with_occlusion_bit_identical(scene):
    """A room-like scene seen from its own points: near surfaces hide far ones (the
    cell-level z test skips cells), and the images are still identical."""
    from mvdesc.ops.normals import estimate_normals

    pts = scene.astype(np.float32)
    nrm = estimate_normals(pts)
    radii = np.full(len(pts), 0.0125, np.float32)
    full, culled, stats = _both(pts, radii, _cameras(pts, nrm, np.arange(0, len(pts), len(pts) // 5)))
    assert torch.equal(full, culled)
    assert (stats["cells_drawn"] < stats["cells_in_frustum"]).any()


def test_float64_bit_identical(scene):
    pts = scene[::4].astype(np.float64)
    rng = np.random.default_rng(3)
    nrm = rng.standard_normal(pts.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    radii = np.full(len(pts), 0.0125)
    mvp = _cameras(pts.astype(np.float32), nrm.astype(np.float32), [1, 77])
    full, culled, _ = _both(pts, radii, mvp.double(), dtype=torch.float64)
    assert torch.equal(full, culled)


def _frustum_edge_points(mvp: np.ndarray, rng, n: int = 4000) -> np.ndarray:
    """Points placed (up to float32 rounding) on the six clip planes of ``mvp`` and at the
    near and far depth: about half round to just inside, half to just outside."""
    inv = np.linalg.inv(mvp.astype(np.float64))
    ndc = rng.uniform(0.0, 1.0, (n, 3))
    face = rng.integers(0, 6, n)
    ndc[np.arange(n), face // 2] = (face % 2).astype(np.float64)  # one coordinate exactly 0 or 1
    ndc[: n // 8, 2] = rng.choice([0.0, 1.0, 1e-7, 1 - 1e-7], n // 8)
    clip = np.concatenate([ndc * 2 - 1, np.ones((n, 1))], 1)
    world = clip @ inv.T
    world = world[:, :3] / world[:, 3:]
    return world.astype(np.float32)


def _eye(mvp: np.ndarray) -> np.ndarray:
    """World position of the camera of ``mvp`` (= P V)."""
    view = np.linalg.inv(perspective_matrix(60.0, ZN, ZF).numpy().astype(np.float64)) @ mvp.astype(np.float64)
    return np.linalg.inv(view)[:3, 3]


@pytest.mark.parametrize("seed", [0, 1])
def test_frustum_boundary_bit_identical(seed):
    """Points on the frustum's faces, its near and far planes: the cell tests must be
    conservative there (a point that rounds inside is drawn by both renderers)."""
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((500, 3)).astype(np.float32) * 0.3
    nrm = np.tile(np.array([[0.0, 0.0, -1.0]], np.float32), (500, 1))
    mvp = _cameras(base, nrm, [0])
    pts = np.concatenate([_frustum_edge_points(mvp[k].numpy(), rng) for k in range(mvp.shape[0])])
    # and points behind every camera and near its eye
    eye_world = np.stack([_eye(m.numpy()) for m in mvp])
    pts = np.concatenate([pts, (eye_world[:, None, :] + rng.standard_normal((8, 200, 3)) * 0.05).reshape(-1, 3)]).astype(np.float32)
    radii = np.full(len(pts), 0.002, np.float32)
    for cell_size in (None, 0.01, 1.0):
        full, culled, stats = _both(pts, radii, mvp, cell_size)
        assert (full > 0).sum() > 100
        assert torch.equal(full, culled)


def test_empty_and_invisible_clouds():
    mvp = _cameras(np.zeros((1, 3), np.float32), np.array([[0, 0, 1.0]], np.float32), [0])
    far = np.full((10, 3), 100.0, np.float32)  # nowhere near any view
    full, culled, stats = _both(far, np.full(10, 0.01, np.float32), mvp)
    assert torch.equal(full, culled) and float(full.abs().sum()) == 0.0
    assert (stats["cells_drawn"] == 0).all()


@pytest.mark.shared
def test_real_fragment_bit_identical():
    need(FRAGMENTS / "cloud_bin_0.ply")
    from mvdesc.io import read_cloud, read_keypoints
    from mvdesc.ops.normals import keypoint_normals

    cloud = read_cloud(FRAGMENTS / "cloud_bin_0.ply")
    kp = read_keypoints(FRAGMENTS / "cloud_bin_0.keypoints.txt")[:6]
    nrm = np.zeros_like(cloud.points)
    nrm[kp] = keypoint_normals(cloud, kp)
    mvp = _cameras(cloud.points, nrm, kp)
    radii = np.full(len(cloud), 0.0125, np.float32)
    full, culled, stats = _both(cloud.points, radii, mvp)
    assert torch.equal(full, culled)
    assert stats["cells_in_frustum"].mean() < 0.5 * stats["cells"]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("size", [32, 64])
def test_disc_span_holds_every_covered_pixel(dtype, size):
    """The small-disc window: every pixel the coverage test passes (``dx*dx + dy*dy <= r*r``
    in the renderer's dtype) lies in ``disc_span``, also for discs whose edge passes exactly
    through pixel centres, the case rounding could break."""
    from mvdesc.render.compiled import disc_span
    from mvdesc.render.constants import SPAN_MARGIN
    from mvdesc.render.rasterize import pixel_centres

    rng = np.random.default_rng(size)
    centres = pixel_centres(size, torch.float32 if dtype == np.float32 else torch.float64).numpy()
    sm1, margin = dtype(size - 1), dtype(SPAN_MARGIN)
    r = rng.uniform(1e-4, 2.0 / (size - 1), 4000).astype(dtype)
    c = rng.uniform(0.0, 1.0, 4000).astype(dtype)
    # edges on pixel centres: c = centre +- r (in the dtype), and centres themselves
    k = rng.integers(0, size, 4000)
    c_edge = np.concatenate([(centres[k] + r).astype(dtype), (centres[k] - r).astype(dtype), centres[k]])
    c_all = np.concatenate([c, c_edge])
    r_all = np.concatenate([r, r, r, r])
    tested = 0
    for ci, ri in zip(c_all, r_all):
        lo, hi = disc_span(ci, ri, sm1, margin)
        d = (ci - centres).astype(dtype)
        covered = np.flatnonzero(d * d <= ri * ri)
        tested += len(covered)
        assert covered.size == 0 or (lo <= covered.min() and covered.max() <= hi), (ci, ri, lo, hi, covered)
        assert hi - lo <= int(2 * ri * sm1) + 2  # and it stays small
    assert tested > 4000


def test_small_discs_at_32_pixels_bit_identical(scene):
    """The bundled models' setting: 32x32 views of a 2.5 cm-sampled scene, discs of about
    half a pixel, so nearly every disc takes the small-disc path."""
    from mvdesc.ops.normals import estimate_normals
    from mvdesc.ops.radii import point_radii
    from mvdesc.ops.sampling import voxel_centroids

    pts = voxel_centroids(scene, 0.025).astype(np.float32)
    nrm = estimate_normals(pts)
    radii = (point_radii(pts, 0.025) * 0.5).astype(np.float32)
    r = MultiViewRenderer(RenderConfig(image_size=32)).eval()
    with torch.no_grad():
        idx = np.arange(0, len(pts), max(1, len(pts) // 8))
        mvp = r.camera_matrices(torch.from_numpy(pts[idx]), torch.from_numpy(nrm[idx])).reshape(-1, 4, 4)
    full = render_numba(torch.from_numpy(pts), torch.from_numpy(radii), mvp, 32, ZN, ZF, r.tan_half_fov)
    culled = render_culled(build_index(pts, radii), mvp, 32, ZN, ZF, r.tan_half_fov)
    assert (full > 0).float().mean() > 0.2
    assert torch.equal(full, culled)
