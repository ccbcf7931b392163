"""`mvdesc.reconstruct.reconstruct` and the batch describe through the ray executor on a real local
Ray cluster of two worker processes: the same bits as the in-process run; a session the job did not
start is left running; a worker that cannot load its model reports the checkpoint's code."""

from __future__ import annotations

import sys

import pytest

ray = pytest.importorskip("ray", reason="the ray executor needs Ray: pip install 'mvdesc[ray]' (the dev extra has it)")

from mvdesc.errors import InputError  # noqa: E402
from mvdesc.executors import WorkerSpec  # noqa: E402
from mvdesc.executors.ray_executor import RayExecutor  # noqa: E402
from mvdesc.reconstruct import ReconstructOptions, reconstruct  # noqa: E402

KEYPOINTS = 200  # the baseline fixture's count (conftest.py)

# pytest imports this file under a name the Ray workers cannot import: its functions travel by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _echo(ctx, x):
    return x


@pytest.fixture
def ray_session():
    """A local cluster of 2 CPUs this test starts itself (the executors find it and keep it)."""
    assert not ray.is_initialized()
    ray.init(address="local", num_cpus=2, include_dashboard=False, object_store_memory=256 * 2**20)
    try:
        yield
    finally:
        ray.shutdown()


def test_ray_runs_equal_the_local_runs_bit_for_bit(baseline, scene, tmp_path, ray_session):
    with RayExecutor(1, WorkerSpec(checkpoint=str(tmp_path / "missing.safetensors"))) as ex:
        with pytest.raises(InputError) as err:
            list(ex.imap(_echo, [1]))
    assert err.value.code == "checkpoint_invalid" and "missing.safetensors" in err.value.message

    from mvdesc.batch import describe_batch, output_paths

    runs = {kind: describe_batch([scene], tmp_path / kind, num_keypoints=50, executor=kind, workers=w)
            for kind, w in (("local", 1), ("ray", 2))}
    assert runs["ray"].described == runs["local"].described == [f"cloud_bin_{k}" for k in range(4)]
    for name in runs["local"].described:
        for a, b in zip(output_paths(tmp_path / "local", name), output_paths(tmp_path / "ray", name)):
            assert a.read_bytes() == b.read_bytes(), b.name

    _, out1, _ = baseline
    out2 = tmp_path / "ray"
    result = reconstruct(scene, out2, ReconstructOptions(num_keypoints=KEYPOINTS), executor="ray", workers=2)
    assert result.summary["counts"]["described"] == 4  # described on the cluster, not taken from the baseline's cache
    assert (out2 / "trajectory.log").read_bytes() == (out1 / "trajectory.log").read_bytes()
    assert (out2 / "edges.json").read_bytes() == (out1 / "edges.json").read_bytes()
    assert ray.is_initialized()  # the job used the session it found and left it running
