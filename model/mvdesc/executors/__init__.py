"""Executors: one module-level function over many items, on local processes or a Ray cluster.

* :class:`~.base.Executor`, :class:`~.base.WorkerSpec`, :class:`~.base.WorkerContext`: the contract (:mod:`.base`).
* :func:`make_executor`: an executor of a kind (``local`` or ``ray``) and size; :func:`check_executor`
  its checks alone.
* :mod:`.worker`, what runs in a worker (import these from there inside the package):
  :func:`worker_context`, the one builder of a worker's context, cached per process and spec and
  used by every executor kind (the model loaded once); :func:`pin_threads`, the thread pinning (torch, numba, Open3D, and the OpenMP / BLAS
  environment read by libraries not yet loaded), returning a function that undoes it.
  :func:`run_task` / :func:`task_result`: a task's outcome as a picklable value and back, so an
  :class:`~mvdesc.errors.InputError` raised in a worker reaches the caller with its code.

The OpenVINO engine's fp32 results do not depend on its thread count, so its threads are left to it.
"""

from __future__ import annotations

import os

from .base import EXECUTOR_KINDS, Executor, WorkerContext, WorkerSpec
from .worker import THREAD_ENV, check_spec, load_worker_model, pin_threads, run_task, task_result, worker_context

__all__ = ["EXECUTOR_KINDS", "THREAD_ENV", "Executor", "WorkerContext", "WorkerSpec", "check_executor", "check_spec",
           "load_worker_model", "make_executor", "pin_threads", "run_task", "task_result", "worker_context"]

def check_executor(kind: str, workers: int, spec: WorkerSpec) -> None:
    """What :func:`make_executor` checks before it starts anything (so a caller can check first
    and write nothing on bad input): InputError ``bad_parameter`` for an unknown kind, a worker
    count below 1 or bad threads, ``missing_extra`` for ``ray`` where Ray is not installed."""
    import importlib.util

    from ..errors import InputError

    if kind not in EXECUTOR_KINDS:
        raise InputError("bad_parameter", f"executor must be one of {EXECUTOR_KINDS}, got {kind!r}")
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise InputError("bad_parameter", f"workers must be a positive integer, got {workers!r}")
    check_spec(spec)
    if kind == "ray" and importlib.util.find_spec("ray") is None:
        raise InputError("missing_extra", "executor 'ray' needs Ray: pip install 'mvdesc[ray]'")


def make_executor(kind: str, workers: int, spec: WorkerSpec, ray_address: str | None = None) -> Executor:
    """An executor of ``kind`` with ``workers`` workers, each holding :func:`worker_context` of
    ``spec``. ``local``: this process for one worker, else a process pool (:mod:`.local`);
    ``ray``: an actor pool on the cluster at ``ray_address`` (None: ``$RAY_ADDRESS``, else a
    local cluster; needs the ``mvdesc[ray]`` extra). Errors: :func:`check_executor`'s."""
    check_executor(kind, workers, spec)
    if kind == "local":
        from .local import LocalExecutor

        return LocalExecutor(workers, spec)
    from .ray_executor import RayExecutor

    return RayExecutor(workers, spec, ray_address or os.environ.get("RAY_ADDRESS") or None)
