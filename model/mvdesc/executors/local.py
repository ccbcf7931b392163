"""The local executor: one worker in this process, or a pool of worker processes on this machine.

Pool workers are started with ``spawn`` (a fresh interpreter: forking a process that holds torch's,
OpenMP's or OpenVINO's threads is unsafe); each pins its threads and loads the model once, in its
initializer, before any task runs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .base import Executor, WorkerContext, WorkerSpec
from .worker import pin_threads, run_task, task_result, worker_context

START_METHOD = "spawn"


def _init_worker(spec: WorkerSpec) -> None:
    """A pool worker's start: Ctrl-C left to the parent (which stops the pool), threads pinned
    for its life, then the model loaded."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pin_threads(spec.threads)
    worker_context(spec)


def _pool_task(spec: WorkerSpec, fn: Callable[[WorkerContext, Any], Any], item: Any) -> tuple:
    return run_task(spec, fn, item)


class LocalExecutor(Executor):
    """``workers`` == 1: every task in this process, in order, the threads pinned for the length
    of each :meth:`imap` and restored after; ``workers`` > 1: a spawned process pool, started
    on the first :meth:`imap` and kept until :meth:`close`."""

    kind = "local"

    def __init__(self, workers: int, spec: WorkerSpec):
        self.workers = int(workers)
        self.spec = spec
        self._pool: ProcessPoolExecutor | None = None

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context(START_METHOD),
                                             initializer=_init_worker, initargs=(self.spec,))
        return self._pool

    def imap(self, fn: Callable[[WorkerContext, Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if not len(items):
            return
        if self.workers == 1:
            yield from self._in_process(fn, items)
            return
        pool = self._get_pool()
        pending: dict[Future, int] = {pool.submit(_pool_task, self.spec, fn, item): i for i, item in enumerate(items)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=pending.__getitem__):
                    i = pending.pop(fut)
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool as exc:
                        raise RuntimeError(
                            "a worker process ended abruptly (killed, out of memory, or a script that starts workers "
                            "without the `if __name__ == '__main__':` guard the spawn start method needs)") from exc
                    yield i, task_result(outcome)
        finally:
            for fut in pending:  # an error, or the caller stopped early: no new work starts
                fut.cancel()

    def _in_process(self, fn, items) -> Iterator[tuple[int, Any]]:
        ctx = worker_context(self.spec)
        restore = pin_threads(self.spec.threads)
        try:
            for i, item in enumerate(items):
                yield i, fn(ctx, item)
        finally:
            restore()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
