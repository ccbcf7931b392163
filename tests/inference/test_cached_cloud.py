"""CachedCloud: a cloud prepared once for many describe calls gives the plain cloud's bits."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from mvdesc.checkpoint import load_checkpoint
from mvdesc.errors import InputError
from mvdesc.inference import CachedCloud, describe, describe_clouds


@pytest.fixture(scope="module")
def model(tiny_checkpoint):
    return load_checkpoint(tiny_checkpoint)


@pytest.fixture(scope="module")
def points(scene):
    return np.ascontiguousarray(scene[::3], dtype=np.float32)


SUBSETS = (np.array([0, 50, 400, 1200]), np.array([2500, 3000, 10, 7, 999, 1500, 2222, 33, 61]))


@pytest.mark.parametrize("options", [{}, {"radius": "per-point", "frame": "local"}, {"exact": True}],
                         ids=["default", "per-point-local", "exact"])
def test_every_subset_of_a_cached_cloud_gets_the_plain_clouds_bits(model, points, options):
    cached = CachedCloud(points.copy())
    before = cached.nbytes
    plain = [describe(points, kp, model, **options) for kp in SUBSETS]
    for kp, want in zip(SUBSETS + SUBSETS[:1], plain + plain[:1]):
        np.testing.assert_array_equal(describe(cached, kp, model, **options), want)
    assert cached.nbytes > before  # the drawn cloud is kept


def test_shared_between_threads(model, points):
    cached = CachedCloud(points.copy())
    subsets = [np.arange(i, 3000, 97)[:12] for i in range(4)]
    with ThreadPoolExecutor(2) as ex:
        got = list(ex.map(lambda kp: describe(cached, kp, model), subsets))
    together = describe_clouds([(cached, subsets[0]), (points, subsets[1]), (cached, subsets[1])], model)
    for kp, g in zip(subsets + subsets[:2], got + [together[0], together[2]]):
        np.testing.assert_array_equal(g, describe(points, kp, model))
    np.testing.assert_array_equal(together[1], got[1])
    assert len(cached._drawn) == 1  # built once for both threads
    np.testing.assert_array_equal(cached.cloud.points, points)  # nothing changed the shared arrays
    with pytest.raises(InputError) as err:  # a bad radius is refused, and nothing is kept for it
        describe(cached, [0], model, radius=-1.0)
    assert err.value.code == "bad_parameter" and len(cached._drawn) == 1


def test_a_point_too_far_to_sample_is_bad_input(points):
    """A cloud whose canonical grid would hold too many cells (one point tens of thousands of km
    away) is refused as input (4xx over HTTP, exit 2), not a failure of the server."""
    from mvdesc.model_file import read_model_file

    mf = read_model_file()  # the bundled default: it samples the cloud
    assert mf.cfg.voxel_size > 0
    far = np.vstack([points, [[4e7, -4e7, 4e7]]]).astype(np.float32)
    with pytest.raises(InputError) as err:
        describe(CachedCloud(far), [0], mf)
    assert err.value.code == "cloud_extent" and "far from the others" in err.value.message
