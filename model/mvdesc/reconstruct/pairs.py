"""Which pairs of fragments a reconstruction registers: all of them, or, past ``max_pairs``, the
neighbours (``sequential``) and then the pairs whose descriptors agree most (a cheap count of
mutual nearest matches on the cached descriptors)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Candidate:
    """A pair to register: fragment ``j`` onto fragment ``i`` (i < j); ``odometry`` when the two
    are neighbours in a sequential run (an edge the pose graph trusts), else a loop closure;
    ``mutual`` the pre-selection's count of mutual descriptor matches (None when not counted)."""

    i: int
    j: int
    odometry: bool
    mutual: int | None = None


def candidate_pairs(n: int, sequential: bool = False, max_pairs: int | None = None,
                    mutual_count: Callable[[int, int], int] | None = None) -> list[Candidate]:
    """The pairs to register among ``n`` fragments, in the order they are reported: every
    ``i < j``; with ``sequential`` the neighbours ``(i, i + 1)`` are odometry edges and come
    first. With ``max_pairs`` below the number of pairs, the neighbours (sequential) are kept
    first and the other pairs ranked by ``mutual_count(i, j)`` (ties by index), the top ones
    kept up to ``max_pairs`` in all. InputError ``bad_parameter`` for ``max_pairs`` < 1."""
    if max_pairs is not None and max_pairs < 1:
        raise InputError("bad_parameter", f"max_pairs must be at least 1, got {max_pairs}")
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    neighbours = [Candidate(i, i + 1, True) for i in range(n - 1)] if sequential else []
    rest = [(i, j) for i, j in pairs if not (sequential and j == i + 1)]
    if max_pairs is None or max_pairs >= len(pairs):
        return neighbours + [Candidate(i, j, False) for i, j in rest]
    if mutual_count is None:
        raise InputError("bad_parameter", "max_pairs needs the pre-selection's match counts")
    if len(neighbours) >= max_pairs:
        return neighbours[:max_pairs]
    counts = [(mutual_count(i, j), i, j) for i, j in rest]
    counts.sort(key=lambda t: (-t[0], t[1], t[2]))
    kept = sorted(counts[:max_pairs - len(neighbours)], key=lambda t: (t[1], t[2]))
    return neighbours + [Candidate(i, j, False, int(c)) for c, i, j in kept]


def mutual_counter(descriptors: Callable[[int], np.ndarray]) -> Callable[[int, int], int]:
    """``(i, j) -> number of mutual nearest neighbours`` between two fragments' descriptors
    (``descriptors(k)``: (K, D) float32), each fragment's descriptors read once."""
    from ..registration import mutual_matches

    cache: dict[int, np.ndarray] = {}

    def get(k: int) -> np.ndarray:
        if k not in cache:
            cache[k] = descriptors(k)
        return cache[k]

    return lambda i, j: int(len(mutual_matches(get(j), get(i))))
