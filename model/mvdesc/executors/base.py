"""The executor contract shared by ``mvdesc reconstruct`` and the batch ``mvdesc describe``.

An executor runs one picklable module-level function ``fn(ctx, item)`` over a list of items on a
pool of workers and yields ``(index, result)`` pairs as they finish, in any order. Each worker
builds one :class:`WorkerContext` from a :class:`WorkerSpec` when it starts (the model is loaded
once per worker, not per task) and pins its intra-op threads to ``spec.threads``, so a task's
result does not depend on which executor or how many workers ran it.

Kinds: ``local`` (:mod:`.local`: in this process for one worker, else a process pool) and
``ray`` (:mod:`.ray_executor`: an actor pool on a Ray cluster; the optional ``mvdesc[ray]`` extra).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

EXECUTOR_KINDS = ("local", "ray")


@dataclass(frozen=True)
class WorkerSpec:
    """What each worker loads once: the checkpoint (None: the bundled default), the describe
    engine and precision, and the intra-op threads every library it calls may use."""

    checkpoint: str | None = None
    engine: str = "auto"
    precision: str = "auto"
    threads: int = 1


@dataclass
class WorkerContext:
    """A worker's state for its whole life: the spec, the loaded model, and a scratch dict a task
    family may use as a per-worker cache (e.g. the last fragments read)."""

    spec: WorkerSpec
    model: Any
    scratch: dict = field(default_factory=dict)


class Executor(ABC):
    """Runs ``fn(ctx, item)`` for every item; ``workers`` is the pool's size."""

    kind: str = ""
    workers: int = 1

    @abstractmethod
    def imap(self, fn: Callable[[WorkerContext, T], R], items: Sequence[T]) -> Iterator[tuple[int, R]]:
        """Yield ``(i, fn(ctx, items[i]))`` for each item as it finishes (any order). An exception
        in a task is raised here, in the caller, after the pool stops taking new work."""

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
