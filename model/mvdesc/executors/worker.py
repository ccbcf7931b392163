"""What runs inside a worker of any executor kind: the context (model loaded once per process),
the thread pinning, and a task's outcome as a picklable value. Imports nothing heavy at module
level: a process-pool worker unpickles it before any library is loaded."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

from .base import WorkerContext, WorkerSpec

# what OpenMP and the BLAS libraries read when they load
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")

_CONTEXTS: dict[WorkerSpec, WorkerContext] = {}


def check_spec(spec: WorkerSpec) -> None:
    from ..errors import InputError

    if not isinstance(spec.threads, int) or isinstance(spec.threads, bool) or spec.threads < 1:
        raise InputError("bad_parameter", f"threads must be a positive integer, got {spec.threads!r}")


def pin_threads(threads: int) -> Callable[[], None]:
    """Limit this process's intra-op threads to ``threads``: torch (when imported), the compiled
    renderer (:mod:`mvdesc._native`, process-wide) and numba's parallel kernels (for the calling
    thread), Open3D (process-wide), and the OpenMP / BLAS
    environment variables read by libraries loaded later. Returns a function that restores the
    previous settings (the environment included)."""
    undo: list[Callable[[], None]] = []
    saved_env = {k: os.environ.get(k) for k in THREAD_ENV}
    for k in THREAD_ENV:
        os.environ[k] = str(threads)

    def restore_env() -> None:
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    undo.append(restore_env)
    from .. import _native, _numba

    native_before = _native.set_num_threads(threads)
    undo.append(lambda: _native.set_num_threads(native_before))
    if _numba.available():  # before torch: starting numba's OpenMP pool resets torch's threads
        numba = _numba.get()
        n_before = numba.get_num_threads()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        undo.append(lambda: numba.set_num_threads(n_before))
    if "torch" in sys.modules:
        torch = sys.modules["torch"]
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        undo.append(lambda: torch.set_num_threads(before))
    from .._open3d import open3d

    o3d = open3d()
    o_before = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(threads)
    undo.append(lambda: o3d.utility.set_max_threads(o_before))

    def restore() -> None:
        for fn in reversed(undo):
            fn()

    return restore


def load_worker_model(checkpoint: str | None):
    """The model a worker describes with: the checkpoint read without torch
    (:func:`~mvdesc.model_file.read_model_file`; describe imports torch only where it must), or
    for the published weights' folder the torch model. A checkpoint that does not read is an
    InputError with the checkpoint's code (``no_checkpoint``, ``checkpoint_invalid``)."""
    from ..errors import InputError
    from ..model_file import CheckpointError, read_model_file, resolve_checkpoint

    try:
        path = resolve_checkpoint(checkpoint)
        if path.is_dir():
            from ..checkpoint import load_model

            return load_model(path)
        return read_model_file(path)
    except CheckpointError as exc:
        raise InputError(exc.code, str(exc)) from None


def worker_context(spec: WorkerSpec) -> WorkerContext:
    """This process's context for ``spec``, built on first use: the model loaded once
    (:func:`load_worker_model`). The threads are not pinned here: a pool worker pins them for
    its life (:func:`pin_threads` in its initializer), the in-process executor for the length
    of one ``imap``."""
    ctx = _CONTEXTS.get(spec)
    if ctx is None:
        check_spec(spec)
        ctx = _CONTEXTS[spec] = WorkerContext(spec=spec, model=load_worker_model(spec.checkpoint))
    return ctx


def run_task(spec: WorkerSpec, fn: Callable[[WorkerContext, Any], Any], item: Any) -> tuple:
    """``fn(worker_context(spec), item)`` as a picklable outcome: ``("ok", result)``, or
    ``("input_error", code, message)`` for an :class:`~mvdesc.errors.InputError` (whose
    arguments do not survive pickling as they are). Other exceptions propagate."""
    from ..errors import InputError

    try:
        return ("ok", fn(worker_context(spec), item))
    except InputError as exc:
        return ("input_error", exc.code, exc.message)


def task_result(outcome: tuple) -> Any:
    """The result of a :func:`run_task` outcome, or its InputError raised again here."""
    if outcome[0] == "ok":
        return outcome[1]
    from ..errors import InputError

    raise InputError(outcome[1], outcome[2])
