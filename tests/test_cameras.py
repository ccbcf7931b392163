"""Camera conventions (see mvdesc.render.cameras)."""

from __future__ import annotations

import math

import torch

from mvdesc.config import RenderConfig
from mvdesc.render import MultiViewRenderer, perspective_matrix, project_points
from mvdesc.render.cameras import local_frames, ndc_to_depth


def test_perspective_matrix_values():
    p = perspective_matrix(60.0, 0.1, 6.0)
    assert p[0, 0] == p[1, 1] == torch.tensor(1.7320508, dtype=torch.float32)
    assert p[2, 2] == torch.tensor(-6.1 / 5.9, dtype=torch.float32)
    assert p[2, 3] == torch.tensor(-1.2 / 5.9, dtype=torch.float32)
    assert p[3, 2] == -1 and torch.count_nonzero(p) == 5


def test_local_frames_are_right_handed_and_follow_the_normal():
    n = torch.nn.functional.normalize(torch.randn(10, 3, dtype=torch.float64), dim=1)
    axes = local_frames(n, torch.tensor([0.1, -1.0, 0.05], dtype=torch.float64))
    torch.testing.assert_close(axes @ axes.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(10, 3, 3))
    torch.testing.assert_close(torch.linalg.det(axes), torch.ones(10, dtype=torch.float64))
    torch.testing.assert_close(axes[:, 2], n)


def test_keypoint_at_image_centre_at_distance_rho():
    r = MultiViewRenderer(RenderConfig(init_seed=1)).double()
    centers = torch.tensor([[0.3, -0.2, 1.5], [0.0, 0.1, 2.0]], dtype=torch.float64)
    normals = torch.nn.functional.normalize(torch.tensor([[0.0, 0.2, -1.0], [0.5, 0.0, -1.0]], dtype=torch.float64), dim=1)
    for df in (1.0, 3.0):
        mvp = r.camera_matrices(centers, normals, dist_factor=df)  # (2, 8, 4, 4)
        for b in range(2):
            proj = project_points(centers[b:b + 1], torch.ones(1, dtype=torch.float64) * 0.01, mvp[b], 0.1, 6.0,
                                  math.tan(math.radians(30)))
            torch.testing.assert_close(proj.x[:, 0], torch.full((8,), 0.5, dtype=torch.float64))
            torch.testing.assert_close(proj.y[:, 0], torch.full((8,), 0.5, dtype=torch.float64))
            rho = r.clamped_viewpoints()[0].double() * df
            # linear depth = eye distance (proj_mat holds float32-rounded entries: ~1e-6 relative)
            torch.testing.assert_close(proj.depth[:, 0], rho, rtol=1e-5, atol=1e-6)
            assert proj.valid.all()


def test_eye_is_on_the_normal_side_and_points_behind_are_culled():
    r = MultiViewRenderer(RenderConfig()).double()
    c = torch.zeros(1, 3, dtype=torch.float64)
    n = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    mvp = r.camera_matrices(c, n)[0]
    behind = torch.tensor([[0.0, 0.0, 2.0]], dtype=torch.float64)  # beyond every eye (rho <= 1)
    below = torch.tensor([[0.0, 0.0, -0.5]], dtype=torch.float64)
    proj = project_points(torch.cat([behind, below]), torch.full((2,), 0.01, dtype=torch.float64), mvp, 0.1, 6.0,
                          math.tan(math.radians(30)))
    assert not proj.valid[:, 0].any()  # behind the cameras
    assert (proj.depth[:, 1][proj.valid[:, 1]] > proj.depth.new_tensor(0.5)).all()


def test_depth_formula_inverts_the_projection():
    z_lin = torch.linspace(0.1, 6.0, 50, dtype=torch.float64)
    clip_z = -(6.1 / 5.9) * -z_lin - 1.2 / 5.9  # P[2, 2] z_cam + P[2, 3] with z_cam = -depth, in float64
    ndc = (clip_z / z_lin + 1) / 2
    torch.testing.assert_close(ndc_to_depth(ndc, 0.1, 6.0), z_lin, rtol=1e-12, atol=1e-12)
