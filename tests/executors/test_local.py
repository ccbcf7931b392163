"""The local executor: in-process and process-pool workers give the same results, pin their
threads, load the model once per worker, and carry a task's InputError (with its code) back."""

from __future__ import annotations

import importlib.util
import os

import pytest

from mvdesc.errors import InputError
from mvdesc.executors import WorkerContext, WorkerSpec, make_executor, pin_threads, worker_context


def _square(ctx: WorkerContext, x: int) -> tuple[int, int, int, str]:
    from mvdesc._open3d import open3d

    ctx.scratch["calls"] = ctx.scratch.get("calls", 0) + 1
    return x * x, open3d().utility.get_max_threads(), os.getpid(), ctx.model.model_id


def _fail_on_three(ctx: WorkerContext, x: int) -> int:
    if x == 3:
        raise InputError("bad_item", f"item {x} is bad")
    return x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_threads_and_model(workers):
    spec = WorkerSpec(threads=1)
    with make_executor("local", workers, spec) as ex:
        out = dict(ex.imap(_square, list(range(6))))
    assert sorted(out) == list(range(6))
    assert [out[i][0] for i in range(6)] == [i * i for i in range(6)]
    assert {out[i][1] for i in range(6)} == {1}  # Open3D pinned to spec.threads in every worker
    assert len({out[i][3] for i in range(6)}) == 1  # the one checkpoint
    pids = {out[i][2] for i in range(6)}
    assert (pids == {os.getpid()}) if workers == 1 else (os.getpid() not in pids)


def test_in_process_restores_threads():
    from mvdesc._open3d import open3d

    o3d = open3d()
    before = o3d.utility.get_max_threads()
    with make_executor("local", 1, WorkerSpec(threads=1)) as ex:
        list(ex.imap(_square, [1, 2]))
    assert o3d.utility.get_max_threads() == before
    restore = pin_threads(1)
    assert o3d.utility.get_max_threads() == 1 and os.environ["OMP_NUM_THREADS"] == "1"
    restore()
    assert o3d.utility.get_max_threads() == before


def test_pin_threads_holds_torch_and_the_compiled_kernels_to_the_count():
    """A fresh process (numba's pool not started yet: starting it resets torch's OpenMP threads,
    so pin_threads starts it before it sets torch's), torch imported first, as in a worker."""
    import subprocess
    import sys

    code = ("import torch; from mvdesc import _native; from mvdesc.executors import pin_threads; restore = pin_threads(1); "
            "print(torch.get_num_threads(), _native.get_num_threads()); restore(); print(_native.get_num_threads() >= 1)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["1", "1", "True"]


def test_context_built_once_per_process():
    spec = WorkerSpec(threads=1)
    assert worker_context(spec) is worker_context(spec)


@pytest.mark.parametrize("workers", [1, 2])
def test_input_error_reaches_caller_with_code(workers):
    with make_executor("local", workers, WorkerSpec()) as ex, pytest.raises(InputError) as err:
        list(ex.imap(_fail_on_three, list(range(6))))
    assert err.value.code == "bad_item" and "item 3" in err.value.message


def test_bad_kind_and_workers():
    with pytest.raises(InputError) as err:
        make_executor("slurm", 1, WorkerSpec())
    assert err.value.code == "bad_parameter"
    with pytest.raises(InputError) as err:
        make_executor("local", 0, WorkerSpec())
    assert err.value.code == "bad_parameter"
    with pytest.raises(InputError) as err:
        make_executor("local", 1, WorkerSpec(threads=0))
    assert err.value.code == "bad_parameter"


def test_ray_without_the_extra(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(InputError) as err:
        make_executor("ray", 2, WorkerSpec())
    assert err.value.code == "missing_extra"
