"""The ray executor on a real local Ray cluster of two worker processes: the same results as the
local executor, one context (one model load) per worker, errors raised in the caller with their
code, and only a cluster it started shut down. A worker whose model does not load, and a whole
reconstruction through Ray: tests/reconstruct/test_reconstruct_ray.py."""

from __future__ import annotations

import os
import sys

import pytest

ray = pytest.importorskip("ray", reason="the ray executor needs Ray: pip install 'mvdesc[ray]' (the dev extra has it)")

from mvdesc.errors import InputError  # noqa: E402
from mvdesc.executors import WorkerSpec, make_executor  # noqa: E402
from mvdesc.executors.ray_executor import RayExecutor  # noqa: E402

# pytest imports this file under a name the Ray workers cannot import: its functions travel by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

SPEC = WorkerSpec(threads=1)


def square(ctx, x: int):
    """A trivial task; it also counts the tasks its worker's context has seen."""
    ctx.scratch["tasks"] = ctx.scratch.get("tasks", 0) + 1
    return x * x


def identity(ctx, x: int):
    """Which worker ran the task, and which context and model it held."""
    ctx.scratch["tasks"] = ctx.scratch.get("tasks", 0) + 1
    return os.getpid(), id(ctx), id(ctx.model), type(ctx.model).__name__, ctx.scratch["tasks"]


def fail_on(ctx, x: int):
    if x == 3:
        raise InputError("planted_error", f"item {x} refused")
    if x == 5:
        raise KeyError("planted")
    return x


def test_ray_pool_matches_local_and_loads_once_per_worker():
    assert not ray.is_initialized()
    items = list(range(12))
    with make_executor("local", 1, SPEC) as local:
        expected = dict(local.imap(square, items))
    ex = make_executor("ray", 2, SPEC)
    try:
        assert isinstance(ex, RayExecutor) and ray.is_initialized()
        assert ray.cluster_resources()["CPU"] == 2  # started here: workers * threads CPUs
        got = list(ex.imap(square, items))
        assert sorted(i for i, _ in got) == items and dict(got) == expected
        seen = [r for _, r in ex.imap(identity, items)]
        pids = {s[0] for s in seen}
        assert len(pids) == 2 and os.getpid() not in pids  # two worker processes, not this one
        for pid in pids:
            mine = [s for s in seen if s[0] == pid]
            assert len({(s[1], s[2]) for s in mine}) == 1, "one context and one model per worker"
            assert mine[0][3] == "ModelFile"  # the bundled default, read without torch
        # every task on a worker saw the same context: its counts run on across both imaps
        assert sum(max(s[4] for s in seen if s[0] == pid) for pid in pids) == 2 * len(items)

        with pytest.raises(InputError) as err:
            list(ex.imap(fail_on, [0, 1, 2, 3, 4]))
        assert err.value.code == "planted_error" and "item 3" in err.value.message
        with pytest.raises(KeyError, match="planted"):
            list(ex.imap(fail_on, [5]))
        assert sorted(r for _, r in ex.imap(fail_on, [0, 1])) == [0, 1]  # the pool still works after a task's error

        with pytest.raises(InputError) as err:  # more CPUs than the cluster has: refused, not left pending
            RayExecutor(3, SPEC)
        assert err.value.code == "ray_too_few_cpus"
        with pytest.raises(InputError) as err:  # another cluster than the one this process is connected to
            RayExecutor(1, SPEC, address="127.0.0.1:1")
        assert err.value.code == "ray_address_conflict"
        port = ray.get_runtime_context().gcs_address.rsplit(":", 1)[1]
        for here in (ray.get_runtime_context().gcs_address, f"127.0.0.1:{port}", "auto"):
            RayExecutor(1, SPEC, address=here).close()  # the cluster it is connected to: accepted
        assert ray.is_initialized()  # a session it did not start is left running
    finally:
        ex.close()
    assert not ray.is_initialized()  # the cluster it started is shut down
    ex.close()  # idempotent


def test_unreachable_address_is_refused_quickly():
    with pytest.raises(InputError) as err:
        RayExecutor(1, SPEC, address="127.0.0.1:1")
    assert err.value.code == "ray_connect_failed"
    with pytest.raises(InputError) as err:
        RayExecutor(1, SPEC, address="no-port-here")
    assert err.value.code == "ray_connect_failed"
    assert not ray.is_initialized()
