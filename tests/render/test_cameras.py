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


PUBLISHED_UP = (-0.0164, -1.0203, 0.0395)  # about the published weights' learned up


def _nudges(dtype):
    g = torch.Generator().manual_seed(0)
    dirs = [torch.tensor(d, dtype=torch.float64) for d in ((1, 0, 0), (0, 0, 1), (0, 1, 0))]
    dirs += list(torch.randn(5, 3, generator=g, dtype=torch.float64))
    return [d.to(dtype) for d in dirs]


def test_frame_is_stable_for_a_normal_exactly_parallel_to_up():
    """Issue 10 item 11: with n == up the cross product is rounding noise (here exactly zero:
    a degenerate frame); a 1e-7 nudge of n must change the frame only slightly."""
    for dtype in (torch.float64, torch.float32):
        up = torch.tensor(PUBLISHED_UP, dtype=dtype)
        u = torch.nn.functional.normalize(up, dim=0)
        for sign in (1.0, -1.0):
            n = sign * u
            base = local_frames(n.view(1, 3), up)[0]
            eye = torch.eye(3, dtype=torch.float64)
            torch.testing.assert_close((base @ base.T).double(), eye, atol=1e-5, rtol=0)  # a proper frame
            assert float(torch.linalg.det(base.double())) > 0.999
            torch.testing.assert_close(base[2], n)
            for d in _nudges(dtype):
                for eps in (1e-7, 1e-4):
                    moved = local_frames((n + eps * d / d.norm()).view(1, 3), up)[0]
                    change = float((moved - base).abs().max())
                    assert change < 200 * eps + 1e-6, (dtype, sign, eps, change)


def test_frames_away_from_up_are_the_published_formula_bit_for_bit():
    up = torch.tensor(PUBLISHED_UP, dtype=torch.float32)
    n = torch.nn.functional.normalize(torch.randn(64, 3, generator=torch.Generator().manual_seed(1)), dim=1)
    z = torch.nn.functional.normalize(n, dim=1)
    u = torch.nn.functional.normalize(up.view(1, 3), dim=1).expand_as(z)
    x = torch.nn.functional.normalize(torch.cross(u, z, dim=1), dim=1)
    y = torch.nn.functional.normalize(torch.cross(z, x, dim=1), dim=1)
    assert torch.equal(local_frames(n, up), torch.stack((x, y, z), dim=1))


def test_views_and_descriptor_stable_for_a_normal_equal_to_up(scene):
    """Render a floor keypoint whose normal is exactly the learned up (and its 1e-7 nudge)."""
    from mvdesc.config import ModelConfig
    from mvdesc.network import MVDescModel

    torch.manual_seed(0)
    net = MVDescModel(ModelConfig()).eval()
    with torch.no_grad():
        net.renderer.up.copy_(torch.tensor([0.0, -1.0, 0.0]))
    pts = torch.from_numpy(scene)
    k = int(torch.argmin((pts - torch.tensor([0.0, 0.5, 1.5])).norm(dim=1)))  # on the floor (y = 0.5)
    n = torch.tensor([[0.0, -1.0, 0.0]])  # faces the origin-side sensor, exactly up
    nudged = torch.nn.functional.normalize(n + torch.tensor([[1e-7, 0.0, 1e-7]]), dim=1)
    radii = torch.full((len(pts),), 0.025)
    with torch.inference_mode():
        imgs = torch.cat([net.render(pts, radii, pts[k:k + 1], nn_) for nn_ in (n, nudged)])
        desc = net.embed_views(imgs)
    assert (imgs[0] > 0).float().mean() > 0.2  # the views see the scene
    assert ((imgs[0] - imgs[1]).abs() > 1e-3).float().mean() < 0.01  # at most a few boundary pixels
    assert float(torch.nn.functional.cosine_similarity(desc[0:1], desc[1:2])) > 0.999


def test_one_up_per_keypoint():
    """A frame reference per keypoint (``ups`` (B, 3)): the checkpoint's up repeated gives the
    same matrices as the shared one; each keypoint's own reference turns its frame about the
    normal; a view direction parallel to a keypoint's reference gets the tilted one."""
    torch.manual_seed(0)
    r = MultiViewRenderer(RenderConfig())
    centres = torch.randn(6, 3)
    normals = torch.nn.functional.normalize(torch.randn(6, 3), dim=1)
    shared = r.camera_matrices(centres, normals)
    repeated = r.camera_matrices(centres, normals, ups=r.up.detach().expand(6, 3).clone())
    torch.testing.assert_close(repeated, shared, rtol=0, atol=1e-6)
    tangent = torch.nn.functional.normalize(torch.cross(normals, torch.randn(6, 3), dim=1), dim=1)
    frames = local_frames(normals, tangent)
    torch.testing.assert_close(frames[:, 2], normals, rtol=0, atol=1e-6)  # z stays the normal
    torch.testing.assert_close(frames[:, 1], tangent, rtol=0, atol=1e-5)  # y is the reference, in the plane
    from mvdesc.render.cameras import safe_up

    d = torch.nn.functional.normalize(torch.randn(2, 4, 3), dim=-1)
    ups = torch.stack([d[0, 1], torch.tensor([0.0, 1.0, 0.0])])  # keypoint 0: view 1 along its reference
    out = safe_up(ups, d)
    assert out.shape == (2, 4, 3) and not torch.allclose(out[0, 1], ups[0]) and torch.equal(out[0, 0], ups[0])
    assert torch.equal(out[1], ups[1].expand(4, 3))
