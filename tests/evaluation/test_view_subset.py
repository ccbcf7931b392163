"""benchmarks.studies.view_subset: a model drawing some of another's learned viewpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmarks.studies.view_subset import view_subset
from mvdesc.checkpoint import load_model


def test_view_subset_keeps_the_chosen_viewpoints_and_every_other_tensor(tiny_checkpoint):
    src = load_model(tiny_checkpoint).model
    out = view_subset(src, [5, 0, 2])
    assert out.cfg.render.num_views == 3 and out.cfg.net == src.cfg.net
    a, b = src.state_dict(), out.state_dict()
    for k in ("renderer.rho", "renderer.phi", "renderer.theta"):
        assert torch.equal(b[k], a[k][[5, 0, 2]])
    assert all(torch.equal(a[k], b[k]) for k in a if k not in ("renderer.rho", "renderer.phi", "renderer.theta"))
    # soft-view pooling takes any number of views: the network runs on 3
    s = src.cfg.render.image_size
    with torch.no_grad():
        d = out.embed_views(torch.rand(2, 3, s, s))
    assert d.shape == (2, src.cfg.net.desc_dim) and np.allclose(np.linalg.norm(d.numpy(), axis=1), 1, atol=1e-5)


@pytest.mark.parametrize("views", [[], [0, 0], [8], [-1]])
def test_view_subset_rejects_bad_indices(tiny_checkpoint, views):
    with pytest.raises(SystemExit):
        view_subset(load_model(tiny_checkpoint).model, views)
