"""A bounded inference pool: ``workers`` threads and at most ``queue_size`` waiting jobs.

A job beyond that is refused at once (the caller answers 503 with Retry-After) instead of
queueing without bound. Each job gets a deadline; work checks it between batches, and a job
that passes it ends with :class:`~mvdesc.inference.DeadlineExceeded`. A slot is freed only when
its thread really finishes, so timed-out work still counts against the limit while it runs.
"""

from __future__ import annotations

import asyncio
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

from mvdesc.inference import DeadlineExceeded


class Overloaded(Exception):
    """The pool and its queue are full."""


class InferencePool:
    def __init__(self, workers: int, queue_size: int, timeout_s: float):
        self.workers = workers
        self.capacity = workers + queue_size
        self.timeout_s = timeout_s
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mvdesc-infer")
        self._lock = threading.Lock()
        self._in_system = 0
        self._running = 0

    @property
    def in_system(self) -> int:
        """Jobs running or waiting."""
        return self._in_system

    @property
    def running(self) -> int:
        return self._running

    def _admit(self) -> None:
        with self._lock:
            if self._in_system >= self.capacity:
                raise Overloaded(f"{self._in_system} requests are already running or queued (limit {self.capacity})")
            self._in_system += 1

    def _release(self) -> None:
        with self._lock:
            self._in_system -= 1

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args, deadline=...)`` on a worker; raises Overloaded or DeadlineExceeded."""
        self._admit()
        deadline = time.monotonic() + self.timeout_s

        def job():
            with self._lock:
                self._running += 1
            try:
                if time.monotonic() > deadline:
                    raise DeadlineExceeded("the request waited in the queue past its time limit")
                return fn(*args, deadline=deadline)
            finally:
                with self._lock:
                    self._running -= 1

        try:
            future = self._executor.submit(job)
        except RuntimeError:  # executor shut down
            self._release()
            raise Overloaded("the server is shutting down") from None
        future.add_done_callback(lambda _f: self._release())
        try:
            # a little grace beyond the deadline: work notices it between batches
            return await asyncio.wait_for(asyncio.wrap_future(future), timeout=self.timeout_s + 30.0)
        except asyncio.TimeoutError:
            raise DeadlineExceeded(f"the request took longer than {self.timeout_s:g} s") from None

    def shutdown(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)
