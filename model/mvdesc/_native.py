"""The ahead-of-time compiled kernels (``mvdesc/csrc/kernels.c``, built by ``setup.py`` as the
extension ``mvdesc._native_kernels``), called through ctypes.

They are the numba kernels of the default describe and register path written in C, operation for
operation: the same bits (``tests/test_native.py``), without numba's per-process cost (its
import and the set-up before the first cached kernel runs: about 0.5 s a process on this
project's machines, paid by every ``mvdesc register`` and every describe process before). Each
function here takes and returns what its numba twin does. ctypes releases the GIL for each call,
as the twins' ``nogil`` does.

Where the extension is missing (no C compiler at install time) or ``MVDESC_NATIVE=0`` is set,
:func:`available` is False and the callers use the numba kernels (then numpy), unchanged.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from types import ModuleType
from typing import Callable

import numpy as np

ABI_VERSION = 4
_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None
_ERROR: str | None = None
_THREADS: int | None = None
_POOL: ThreadPoolExecutor | None = None

_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double
_F = ctypes.c_float
_SIGNATURES = {
    "mv_abi_version": ([], _I),
    "mv_voxel_keys": ([_P, _I, _I, _D, _D, _D, _P, _P, _P], None),
    "mv_dense_slots": ([_P, _I, _I, _P], _I),
    "mv_dense_cells": ([_P, _I, _P, _P, _P], None),
    "mv_project": ([_P, _I, _I, _P, _P], None),
    "mv_nearest_other": ([_P, _I, _P, _P, _I, _P, _I, _P], None),
    "mv_compatibility_bits": ([_P, _P, _I, _F, _P], _I),
    "mv_second_order_counts": ([_P, _I, _I, _P, _I, _I], None),
    "mv_symmetric_matvec": ([_P, _I, _I, _I, _P, _P], None),
    "mv_top_rows": ([_P, _I, _I, _P, _I, _P], None),
    "mv_hypothesis_support": ([_P, _P, _I, _P, _I, _F, _P], None),
    "mv_render_culled": ([_P, _P, _P, _P, _P, _P, _P, _P, _I, _P, _I, _I, _P, _P, _I, _P, _P, _P, _P], _I),
    "mv_grid_nearest": ([_P, _P, _I, _I, _D, _P], None),
    "mv_grid_count": ([_P, _P, _I, _I, _D, _P], None),
    "mv_grid_pairs": ([_P, _I, _D, _P, _I], _I),
    "mv_grid_knn": ([_P, _P, _I, _I, _D, _P, _P], None),
    "mv_grid_within": ([_P, _P, _I, _I, _D, _P, _P, _P, _I], _I),
    "mv_grid_nearest_index": ([_P, _P, _I, _I, _D, _P, _P], None),
}


class _RenderSettings(ctypes.Structure):
    """kernels.c's ``RenderSettings``: the culled renderer's margins and sizes (render/constants.py)."""

    _fields_ = [("plane_margin", _D), ("z_margin", _D), ("screen_margin", _D), ("span_margin", _D),
                ("small_disc", _D), ("quad_disc", _D), ("tile", _I), ("chunk", _I)]


class _Grid(ctypes.Structure):
    """kernels.c's ``Grid``: an :class:`~mvdesc.ops.neighbours.CellGrid`'s buckets."""

    _fields_ = [("x", _P), ("y", _P), ("z", _P), ("keys", _P), ("order", _P), ("n", _I), ("lo", _P), ("h", _D),
                ("top", _P), ("span", _P), ("pad", _I), ("cols", _P)]


def _load() -> ctypes.CDLL | None:
    global _LIB, _ERROR
    if _LIB is not None or _ERROR is not None:
        return _LIB
    with _LOCK:
        if _LIB is not None or _ERROR is not None:
            return _LIB
        if os.environ.get("MVDESC_NATIVE", "").strip() == "0":
            _ERROR = "turned off (MVDESC_NATIVE=0)"
            return None
        spec = importlib.util.find_spec("mvdesc._native_kernels")
        if spec is None or not spec.origin:
            _ERROR = "not built (the package was installed without a C compiler)"
            return None
        try:
            lib = ctypes.CDLL(spec.origin)
            for name, (args, res) in _SIGNATURES.items():
                fn = getattr(lib, name)
                fn.argtypes, fn.restype = args, res
            if lib.mv_abi_version() != ABI_VERSION:
                raise OSError(f"ABI {lib.mv_abi_version()}, this package expects {ABI_VERSION}: rebuild it (pip install -e .)")
        except (OSError, AttributeError) as exc:
            _ERROR = f"cannot be loaded ({type(exc).__name__}: {exc})"
            return None
        _LIB = lib
    return _LIB


def available() -> bool:
    """Whether the compiled kernels are built and loadable here (loads them: about a millisecond)."""
    return _load() is not None


def any_compiled() -> bool:
    """Whether a compiled twin of each numpy definition runs here: these kernels, else numba's."""
    from . import _numba

    return available() or _numba.available()


def twins(numba_kernels: Callable[[], ModuleType]) -> ModuleType:
    """The compiled twins of a module's numpy definitions, as one namespace: this module where its
    kernels are built, else the numba module that ``numba_kernels()`` imports (only then: numba's
    import is what these kernels spare a process; its kernels have these functions' names and
    arguments). The one place a caller picks C or numba; whether either runs is :func:`any_compiled`."""
    return sys.modules[__name__] if available() else numba_kernels()


def error() -> str:
    """Why :func:`available` is False ('' where it is True)."""
    return "" if available() else str(_ERROR)


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _c(a, dtype) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=dtype)


def _points(pts: np.ndarray) -> tuple[np.ndarray, int]:
    """(N, 3) float32 or float64 points, C-contiguous, and whether they are float32."""
    p = np.asarray(pts)
    if p.dtype not in (np.float32, np.float64) or p.ndim != 2 or p.shape[1] != 3:
        raise TypeError(f"points must be (N, 3) float32 or float64, got {p.dtype} {p.shape}")
    return np.ascontiguousarray(p), int(p.dtype == np.float32)


# ------------------------------------------------------------------ sampling (ops/sampling_kernels.py)

def voxel_keys(pts: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The numba ``voxel_keys``: (keys (N,) int64, span (3,) int64; span[0] = -1 when out of range)."""
    from .ops.sampling_constants import MAX_CELL, MAX_KEY

    p, f32 = _points(pts)
    keys = np.empty(len(p), np.int64)
    span = np.zeros(3, np.int64)
    cell = np.empty((len(p), 3), np.int64)
    _load().mv_voxel_keys(_ptr(p), f32, len(p), float(voxel), MAX_CELL, MAX_KEY, _ptr(cell), _ptr(keys), _ptr(span))
    return keys, span


def dense_cells(keys: np.ndarray, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The numba ``dense_cells``: (inverse (N,) int64, counts (M,) int64) for keys in ``[0, cells)``."""
    k = _c(keys, np.int64)
    if len(k) and (k.min() < 0 or k.max() >= cells):
        raise ValueError("keys must lie in [0, cells)")
    slot = np.full(int(cells), -1, np.int32)
    lib = _load()
    m = lib.mv_dense_slots(_ptr(k), len(k), int(cells), _ptr(slot))
    inverse = np.empty(len(k), np.int64)
    counts = np.zeros(m, np.int64)
    lib.mv_dense_cells(_ptr(k), len(k), _ptr(slot), _ptr(inverse), _ptr(counts))
    return inverse, counts


# ------------------------------------------------------------------ radii (ops/radii_kernels.py)

def project(pts: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The numba ``project``: float64 projections (N,) of (N, 3) points on a unit ``direction`` (3,)."""
    p, f32 = _points(pts)
    d = _c(direction, np.float64)
    out = np.empty(len(p), np.float64)
    _load().mv_project(_ptr(p), f32, len(p), _ptr(d), _ptr(out))
    return out


def nearest_other(pts: np.ndarray, key: np.ndarray, order: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The numba ``nearest_other``: the distance (Q,) float64 from each point ``order[start[j]]`` to its nearest other."""
    p, f32 = _points(pts)
    key, order, start = _c(key, np.float64), _c(order, np.int64), _c(start, np.int64)
    out = np.empty(len(start), np.float64)
    _load().mv_nearest_other(_ptr(p), f32, _ptr(key), _ptr(order), len(order), _ptr(start), len(start), _ptr(out))
    return out


# ------------------------------------------------------------------ SC2 (registration/sc2_kernels.py)

def compatibility_bits(src: np.ndarray, tgt: np.ndarray, compat) -> np.ndarray:
    """``compatibility_bits``: (N, ceil(N / 64)) uint64 of (N, 3) float32 ``src`` / ``tgt``."""
    s, t = _c(src, np.float32), _c(tgt, np.float32)
    n = len(s)
    out = np.zeros((n, (n + 63) // 64), np.uint64)
    if _load().mv_compatibility_bits(_ptr(s), _ptr(t), n, float(np.float32(compat)), _ptr(out)) != 0:
        raise MemoryError("compatibility_bits: out of memory")
    return out


def second_order_counts(bits: np.ndarray, n: int, out: np.ndarray) -> None:
    """``second_order_counts``: fill ``out`` (N, >= N) uint16 or uint32, zeros on entry."""
    if out.dtype not in (np.uint16, np.uint32) or not out.flags.c_contiguous or out.shape[0] < n or out.shape[1] < n:
        raise TypeError("out must be a C-contiguous (N, >= N) uint16 or uint32 array")
    b = _c(bits, np.uint64)
    _load().mv_second_order_counts(_ptr(b), b.shape[1], int(n), _ptr(out), out.shape[1], int(out.dtype == np.uint32))


def symmetric_matvec(m: np.ndarray, n: int, v: np.ndarray) -> np.ndarray:
    """``symmetric_matvec``: (N,) float64 ``w_i = sum_j m[j, i] v[j]`` for (N, >= N) uint16 / uint32 ``m``."""
    if m.dtype not in (np.uint16, np.uint32) or not m.flags.c_contiguous:
        raise TypeError("m must be a C-contiguous uint16 or uint32 array")
    vv = _c(v, np.float64)
    out = np.empty(int(n), np.float64)
    _load().mv_symmetric_matvec(_ptr(m), m.shape[1], int(n), int(m.dtype == np.uint32), _ptr(vv), _ptr(out))
    return out


def top_rows(rows: np.ndarray, first: np.ndarray, k: int) -> np.ndarray:
    """``top_rows``: (S, k) int64, per row of (S, N) float32 the column ``first[s]`` then the k - 1 largest others."""
    r, f = _c(rows, np.float32), _c(first, np.int64)
    out = np.empty((r.shape[0], int(k)), np.int64)
    _load().mv_top_rows(_ptr(r), r.shape[0], r.shape[1], _ptr(f), int(k), _ptr(out))
    return out


def hypothesis_support(rot: np.ndarray, trans: np.ndarray, src: np.ndarray, tgt: np.ndarray, distance) -> np.ndarray:
    """``hypothesis_support``: (H, N) bool, correspondence n within ``distance`` of pose h."""
    r, t = _c(rot, np.float32), _c(trans, np.float32)
    cols = np.ascontiguousarray(np.concatenate([np.asarray(src, np.float32).T, np.asarray(tgt, np.float32).T]))
    n = cols.shape[1]
    out = np.empty((r.shape[0], n), np.bool_)
    _load().mv_hypothesis_support(_ptr(r), _ptr(t), r.shape[0], _ptr(cols), n, float(np.float32(distance)), _ptr(out))
    return out


# ------------------------------------------------------------------ renderer (render/compiled.py)

def get_num_threads() -> int:
    """Threads :func:`render_culled` splits its images among: :func:`set_num_threads`'s, else
    every core this process may run on (as numba's default)."""
    if _THREADS is not None:
        return _THREADS
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def set_num_threads(n: int | None) -> int | None:
    """Limit :func:`render_culled` to ``n`` threads (None: every core); the images do not depend
    on it. Returns the limit it replaces."""
    global _THREADS
    if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
        raise ValueError("threads must be a positive integer or None")
    before, _THREADS = _THREADS, n
    return before


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=max(1, (os.cpu_count() or 2) - 1), thread_name_prefix="mvdesc-native")
        return _POOL


def render_culled(xs, ys, zs, radii, start, clo, chi, crmax, mvp, consts, centres, zbuf, images, visited) -> None:
    """``_render_culled_kernel``'s arguments and results, float32 only: images split into blocks
    drawn by up to :func:`get_num_threads` threads (the calling one among them); each image is
    drawn by one thread, so the images do not depend on their number."""
    from .render import constants as k

    arrays = [xs, ys, zs, radii, mvp, consts, centres, zbuf, images]
    if any(a.dtype != np.float32 or not a.flags.c_contiguous for a in arrays):
        raise TypeError("render_culled takes C-contiguous float32 arrays")
    start, clo, chi, crmax = _c(start, np.int64), _c(clo, np.float64), _c(chi, np.float64), _c(crmax, np.float64)
    if visited.dtype != np.int64 or not visited.flags.c_contiguous:
        raise TypeError("visited must be a C-contiguous int64 array")
    cfg = _RenderSettings(k.PLANE_MARGIN, k.Z_MARGIN, k.SCREEN_MARGIN, k.SPAN_MARGIN, k.SMALL_DISC, k.QUAD_DISC, k.TILE, k.CHUNK)
    lib = _load()
    m_count, s = mvp.shape[0], centres.shape[0]
    fixed = [_ptr(xs), _ptr(ys), _ptr(zs), _ptr(radii), _ptr(start), _ptr(clo), _ptr(chi), _ptr(crmax), len(crmax), _ptr(mvp)]
    tail = [_ptr(consts), _ptr(centres), s, _ptr(zbuf), _ptr(images), _ptr(visited), ctypes.byref(cfg)]

    def draw(m0: int, m1: int) -> None:
        if lib.mv_render_culled(*fixed, m0, m1, *tail) != 0:
            raise MemoryError("render_culled: out of memory")

    threads = min(get_num_threads(), m_count)
    if threads <= 1:
        draw(0, m_count)
        return
    # blocks of a few images, taken in turn by the caller and its helpers (balances uneven views)
    step = max(1, m_count // (4 * threads))
    blocks = iter(range(0, m_count, step))
    lock = threading.Lock()

    def worker() -> None:
        while True:
            with lock:
                m0 = next(blocks, None)
            if m0 is None:
                return
            draw(m0, min(m0 + step, m_count))

    helpers = [_pool().submit(worker) for _ in range(threads - 1)]
    try:
        worker()
    finally:
        for h in helpers:  # one still queued (a busy pool) has nothing left to do
            if not h.cancel():
                h.result()


# ------------------------------------------------------------------ fixed-radius search (ops/neighbours.py)

# A grid gets a table of its cell columns (8 bytes each) when it has at most this many per point,
# or at most MIN_COLUMNS; sparser ones search every point's keys (the same answers, slower)
COLUMNS_PER_POINT = 4
MIN_COLUMNS = 1 << 16


class GridHandle:
    """A :class:`~mvdesc.ops.neighbours.CellGrid` as kernels.c reads it (the arrays it points
    into are held here, so they live as long as the handle)."""

    def __init__(self, grid) -> None:
        self._keep = [_c(grid.xyz[0], np.float64), _c(grid.xyz[1], np.float64), _c(grid.xyz[2], np.float64),
                      _c(grid.sorted, np.int64), _c(grid.order, np.int64), _c(grid.lo, np.float64),
                      _c(grid.top, np.int64), _c(grid.span, np.int64)]
        x, y, z, keys, order, lo, top, span = self._keep
        self.n = len(keys)
        columns = int(span[0]) * int(span[1])
        cols = None
        if columns <= max(COLUMNS_PER_POINT * self.n, MIN_COLUMNS):
            # where each (x, y) column of cells starts: a column's keys are span2 consecutive ones
            cols = np.searchsorted(keys, np.arange(columns + 1, dtype=np.int64) * int(span[2]), side="left")
            self._keep.append(cols)
        self.struct = _Grid(_ptr(x), _ptr(y), _ptr(z), _ptr(keys), _ptr(order), self.n, _ptr(lo), float(grid.h),
                            _ptr(top), _ptr(span), int(grid.pad), None if cols is None else _ptr(cols))


def grid_nearest(handle: GridHandle, queries: np.ndarray, reach: int, bound2: float) -> np.ndarray:
    """Distance (Q,) float64 from each of ``queries`` (Q, 3) to its nearest grid point at squared
    distance below ``bound2``, inf where none (every such point within ``reach`` cells)."""
    q = _c(queries, np.float64)
    out = np.empty(len(q), np.float64)
    _load().mv_grid_nearest(ctypes.byref(handle.struct), _ptr(q), len(q), int(reach), float(bound2), _ptr(out))
    return out


def grid_count(handle: GridHandle, queries: np.ndarray, reach: int, bound2: float) -> np.ndarray:
    """How many grid points (Q,) int64 lie at squared distance at most ``bound2`` from each query."""
    q = _c(queries, np.float64)
    out = np.empty(len(q), np.int64)
    _load().mv_grid_count(ctypes.byref(handle.struct), _ptr(q), len(q), int(reach), float(bound2), _ptr(out))
    return out


def grid_pairs(handle: GridHandle, reach: int, bound2: float) -> np.ndarray:
    """The pairs (P, 2) int64 ``(i, j)``, i < j, of grid points at squared distance at most
    ``bound2``, in no set order."""
    lib = _load()
    cap = 4 * max(handle.n, 1)
    while True:
        out = np.empty((cap, 2), np.int64)
        total = lib.mv_grid_pairs(ctypes.byref(handle.struct), int(reach), float(bound2), _ptr(out), cap)
        if total <= cap:
            return out[:total]
        cap = total


# ------------------------------------------------------------------ neighbour lists (ops/neighbours.py)

# queries below which a neighbour-list call runs on the calling thread alone
SPLIT_QUERIES = 4096


def _by_rows(count: int, run, per_thread: int | None = None) -> list:
    """``run(a, b)`` over rows ``0 .. count`` in up to :func:`get_num_threads` contiguous blocks of
    at least ``per_thread`` rows (default: half of :data:`SPLIT_QUERIES`), the calling thread
    taking the first (each row's answer is its own, so they do not depend on the split). Returns
    the blocks' results in row order."""
    per_thread = SPLIT_QUERIES // 2 if per_thread is None else per_thread
    threads = min(get_num_threads(), max(1, count // per_thread))
    if threads <= 1:
        return [run(0, count)]
    edges = np.linspace(0, count, threads + 1).astype(np.int64)
    helpers = [_pool().submit(run, int(a), int(b)) for a, b in zip(edges[1:-1], edges[2:])]
    try:
        first = run(0, int(edges[1]))
    finally:  # the helpers finish (or raise) before this thread returns or raises
        rest = [h.result() for h in helpers]
    return [first, *rest]


def grid_knn(handle: GridHandle, queries: np.ndarray, k: int, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest grid points to each of ``queries`` (Q, 3), in (squared distance, index)
    order: indices (Q, k) int64 and squared distances (Q, k) float64 (-1 / inf for a query that
    is not finite). ``k`` at most the grid's points."""
    q = _c(queries, np.float64)
    idx = np.empty((len(q), k), np.int64)
    d2 = np.empty((len(q), k), np.float64)
    lib = _load()
    _by_rows(len(q), lambda a, b: lib.mv_grid_knn(ctypes.byref(handle.struct), _ptr(q[a:b]), b - a, int(k), float(margin),
                                                  _ptr(idx[a:b]), _ptr(d2[a:b])))
    return idx, d2


# queries per thread below which a radius-list call runs on the calling thread alone: each query
# gathers and sorts its whole list (hundreds of points for a keypoint frame), so far fewer than
# SPLIT_QUERIES make a share worth a thread
SPLIT_WITHIN = 64


def grid_within(handle: GridHandle, queries: np.ndarray, reach: int, bound2: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid points strictly within squared distance ``bound2`` of each of ``queries`` (Q, 3),
    in (squared distance, index) order, query after query: counts (Q,), indices (T,) int64 and
    squared distances (T,) float64. The queries are split into up to :func:`get_num_threads`
    contiguous blocks (each list is its query's own, so the answer does not depend on the split)."""
    q = _c(queries, np.float64)
    parts = _by_rows(len(q), lambda a, b: _grid_within(handle, q[a:b], reach, bound2), SPLIT_WITHIN)
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate([part[n] for part in parts]) for n in range(3))


def _grid_within(handle: GridHandle, q: np.ndarray, reach: int, bound2: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`grid_within` of C-contiguous float64 queries ``q`` on the calling thread."""
    lib = _load()
    counts = np.empty(len(q), np.int64)
    cap = 64 * max(len(q), 1)
    while True:
        idx = np.empty(cap, np.int64)
        d2 = np.empty(cap, np.float64)
        total = lib.mv_grid_within(ctypes.byref(handle.struct), _ptr(q), len(q), int(reach), float(bound2),
                                   _ptr(counts), _ptr(idx), _ptr(d2), cap)
        if total < 0:
            raise MemoryError("neighbour lists: out of memory")
        if total <= cap:
            return counts, idx[:total], d2[:total]
        cap = total


def grid_nearest_index(handle: GridHandle, queries: np.ndarray, reach: int, bound2: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Index (Q,) int64 of each query's nearest grid point strictly within squared distance
    ``bound2`` (ties: the lower index; -1 where none) and its squared distance (Q,) (inf where none)."""
    q = _c(queries, np.float64)
    idx = np.empty(len(q), np.int64)
    d2 = np.empty(len(q), np.float64)
    lib = _load()
    _by_rows(len(q), lambda a, b: lib.mv_grid_nearest_index(ctypes.byref(handle.struct), _ptr(q[a:b]), b - a, int(reach),
                                                            float(bound2), _ptr(idx[a:b]), _ptr(d2[a:b])))
    return idx, d2
