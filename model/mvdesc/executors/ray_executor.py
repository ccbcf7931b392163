"""The ``ray`` executor: an actor pool on a Ray cluster (the optional ``mvdesc[ray]`` extra).

Each of the ``workers`` actors reserves ``spec.threads`` CPUs and builds its
:class:`~mvdesc.executors.base.WorkerContext` once, in its constructor, with
:func:`mvdesc.executors.worker_context` (so the model is loaded once per worker and its threads
pinned as in the local pool); tasks go to whichever actor is free, carry their index, and come
back as they finish. Ray is imported only when an executor is made: importing mvdesc never
imports it.

The cluster: ``address`` (``--ray-address``), else ``$RAY_ADDRESS``, else a local one started
here with ``workers * threads`` CPUs. A Ray session this process already has is used as it is.
Only a cluster this executor started is shut down by :meth:`RayExecutor.close`.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from ..errors import InputError
from .base import Executor, R, T, WorkerContext, WorkerSpec
from .worker import task_result

# tasks queued on each actor beyond the one it runs, so it never waits for the driver
_QUEUED_PER_ACTOR = 1
# a started local cluster's shared-memory object store (bytes): tasks move paths and small arrays
_LOCAL_OBJECT_STORE = 256 * 2**20
# seconds a host:port address has to accept a connection (Ray itself retries for minutes)
_CONNECT_TIMEOUT_S = 10.0


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise InputError("missing_extra", "executor 'ray' needs Ray: pip install 'mvdesc[ray]'") from exc
    return ray


def _check_reachable(address: str) -> None:
    """Refuse, quickly, a ``host:port`` address nothing listens at; ``auto`` and ``ray://``
    addresses are left to Ray."""
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise InputError("ray_connect_failed", f"a Ray address is host:port, auto or ray://host:port, got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise InputError("ray_connect_failed", f"no Ray cluster answers at {address}: {exc}") from None


def _same_cluster(ray, address: str, current: str) -> bool:
    """Whether ``address`` names the cluster at ``current`` (the GCS ``ip:port`` this process is
    connected to): the same port, and a host that resolves to its IP (this node's for a loopback
    name). ``auto`` and ``ray://`` addresses are taken to match: they cannot be told apart here."""
    if address == "auto" or "://" in address:
        return True
    try:
        host, port = address.rsplit(":", 1)
        c_host, c_port = current.rsplit(":", 1)
        ip = socket.gethostbyname(host.strip("[]"))
        if ipaddress.ip_address(ip).is_loopback:
            ip = ray.util.get_node_ip_address()
        return port == c_port and ip == socket.gethostbyname(c_host)
    except (ValueError, OSError):
        return False


class _Worker:
    """One actor: threads pinned for its life and its context built once, as a local pool
    worker's. A failure to build the context is the outcome of every task it is given, so the
    caller sees the original error (an InputError keeps its code) rather than a dead actor."""

    def __init__(self, spec: WorkerSpec) -> None:
        from .worker import pin_threads, run_task

        self.spec = spec
        self.failed: tuple | None = None
        pin_threads(spec.threads)
        outcome = run_task(spec, _build, None)
        if outcome[0] != "ok":
            self.failed = outcome

    def run(self, fn: Callable[[WorkerContext, Any], Any], index: int, item: Any) -> tuple[int, tuple]:
        """``(index, outcome)``: the outcome of ``fn(ctx, item)`` as :func:`~mvdesc.executors.run_task` gives it."""
        from .worker import run_task

        return index, self.failed or run_task(self.spec, fn, item)


def _build(ctx: WorkerContext, _: None) -> int:
    """A no-op task: its only effect, building the context, is done by ``run_task``."""
    return os.getpid()


class RayExecutor(Executor):
    """``workers`` actors of ``spec.threads`` CPUs each on the cluster at ``address``
    (else ``$RAY_ADDRESS``, else a local cluster started here).

    Raises ``InputError`` ``missing_extra`` (Ray not installed), ``ray_connect_failed`` (no
    cluster at the address), ``ray_address_conflict`` (this process is connected to another
    cluster already), ``ray_too_few_cpus`` (the cluster has fewer CPUs than the pool
    reserves: its actors would never start) and, from the first :meth:`imap`, whatever a worker
    met building its context (e.g. ``no_checkpoint``).
    """

    kind = "ray"

    def __init__(self, workers: int, spec: WorkerSpec, address: str | None = None) -> None:
        if workers < 1:
            raise InputError("bad_parameter", f"workers must be at least 1, got {workers}")
        ray = _import_ray()
        self.workers, self.spec = workers, spec
        self._ray = ray
        self._started = False
        self._actors: list = []
        need = workers * max(1, spec.threads)
        address = address or os.environ.get("RAY_ADDRESS") or None
        if ray.is_initialized():
            current = ray.get_runtime_context().gcs_address
            if address and not _same_cluster(ray, address, current):
                raise InputError("ray_address_conflict", f"this process is already connected to the Ray cluster at {current}, not {address}")
        else:
            if address:
                _check_reachable(address)
            try:
                if address:
                    ray.init(address=address, log_to_driver=True)
                else:
                    ray.init(address="local", num_cpus=need, include_dashboard=False, object_store_memory=_LOCAL_OBJECT_STORE)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise InputError("ray_connect_failed", f"cannot start or reach a Ray cluster at {address or 'local'}: {exc}") from exc
            self._started = True
        try:
            have = ray.cluster_resources().get("CPU", 0.0)
            if have < need:
                raise InputError("ray_too_few_cpus", f"{workers} workers of {spec.threads} thread(s) need {need} CPUs; the Ray cluster has {have:g}")
            actor = ray.remote(num_cpus=max(1, spec.threads))(_Worker)
            self._actors = [actor.remote(spec) for _ in range(workers)]
        except BaseException:
            self.close()
            raise

    def imap(self, fn: Callable[[WorkerContext, T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        ray = self._ray
        if not self._actors:
            raise RuntimeError("RayExecutor is closed")
        fn_ref = ray.put(fn)
        pending: dict = {}  # object ref -> the actor running it
        todo = iter(enumerate(items))

        def submit(actor) -> bool:
            nxt = next(todo, None)
            if nxt is None:
                return False
            pending[actor.run.remote(fn_ref, nxt[0], nxt[1])] = actor
            return True

        for _ in range(1 + _QUEUED_PER_ACTOR):
            for actor in self._actors:
                submit(actor)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            actor = pending.pop(done[0])
            try:
                index, outcome = ray.get(done[0])
                result = task_result(outcome)  # an InputError in the task is raised again here, with its code
            except BaseException as exc:
                for ref in pending:  # nothing more is submitted, nothing queued runs
                    try:
                        ray.cancel(ref)
                    except Exception:  # already finished, or not cancellable on this Ray
                        pass
                cause = getattr(exc, "cause", None)  # another exception in a task: raised as the task raised it
                if isinstance(exc, ray.exceptions.RayTaskError) and isinstance(cause, BaseException):
                    raise cause from exc
                raise
            submit(actor)
            yield index, result

    def close(self) -> None:
        """Kill the actors; shut Ray down only if this executor started it (idempotent)."""
        ray = self._ray
        for actor in self._actors:
            try:
                ray.kill(actor)
            except Exception:  # already gone with its node
                pass
        self._actors = []
        if self._started and ray.is_initialized():
            ray.shutdown()
        self._started = False
