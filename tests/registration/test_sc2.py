"""SC2's compiled kernels against their numpy definitions, bit for bit (the estimator's own
behaviour is tested in test_estimators.py)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from registration_cases import apply, rigid

from mvdesc import _numba
from mvdesc.registration import Sc2Options, rotation_error_deg
from mvdesc.registration.sc2 import (
    _fma32,
    compatibility,
    compatibility_bits,
    hypothesis_support,
    pairwise_lengths,
    sc2_estimate,
    second_order,
    second_order_counts,
    spectral_scores,
    top_rows,
    unpack_bits,
    weighted_kabsch,
)

pytestmark = pytest.mark.skipif(not _numba.available(), reason=f"numba unavailable: {_numba.error()}")


def scene(n, right, seed):
    """``n`` correspondences in a 4 m room, the first ``right`` under one rigid pose (5 mm noise)."""
    g = np.random.default_rng(seed)
    src = g.uniform(-2, 2, (n, 3))
    tgt = g.uniform(-2, 2, (n, 3))
    tgt[:right] = apply(rigid(seed), src[:right]) + g.normal(scale=0.005, size=(right, 3))
    return src, tgt


def _round32(x: Fraction) -> np.float32:
    """The float32 nearest the exact rational ``x``, ties to even."""
    r = np.float32(float(x))
    near = [np.nextafter(r, np.float32(-np.inf)), r, np.nextafter(r, np.float32(np.inf))]
    best = min(near, key=lambda c: (abs(Fraction(float(c)) - x), int(np.array(c).view(np.uint32)) & 1))
    return np.float32(best)


def test_fma32_rounds_once():
    """The numpy fused multiply-add against exact rationals: on products that are float32
    rounding midpoints plus a term too small for float64 to keep beside them (where rounding
    twice goes wrong), and on random values."""
    g = np.random.default_rng(0)
    i, j = (2 * g.integers(0, 2**9, 300) + 1 for _ in range(2))
    a = (1 + i * 2.0**-12).astype(np.float32)  # a * b = 1 + ... + (odd) 2^-24: a float32 midpoint
    b = (1 + j * 2.0**-12).astype(np.float32)
    c = (g.choice([-1.0, 1.0], 300) * g.uniform(1, 2, 300) * 2.0**-60).astype(np.float32)
    a = np.concatenate([a, g.standard_normal(300).astype(np.float32)])
    b = np.concatenate([b, (g.standard_normal(300) * 1e3).astype(np.float32)])
    c = np.concatenate([c, (g.standard_normal(300) * 1e-3).astype(np.float32)])
    got = _fma32(a, b, c)
    want = [_round32(Fraction(float(x)) * Fraction(float(y)) + Fraction(float(z))) for x, y, z in zip(a, b, c)]
    assert got.dtype == np.float32 and np.array_equal(got, np.array(want, dtype=np.float32))
    naive = ((a.astype(np.float64) * b) + c).astype(np.float32)
    assert not np.array_equal(naive, got)  # the cases do reach the double-rounding trap


@pytest.mark.parametrize("n", [3, 64, 65, 301])
def test_kernels_give_the_definitions_bits(n):
    src, tgt = scene(n, max(3, n // 10), seed=n)
    bits = compatibility_bits(src, tgt, 0.1, compiled=True)
    assert bits.dtype == np.uint64 and bits.shape == (n, (n + 63) // 64)
    assert np.array_equal(bits, compatibility_bits(src, tgt, 0.1, compiled=False))
    c = unpack_bits(bits, n)
    assert np.array_equal(c, compatibility(src, tgt, 0.1)) and np.array_equal(c, c.T) and not np.diag(c).any()
    counts = second_order_counts(bits, n, compiled=True)
    assert np.array_equal(counts, second_order_counts(bits, n, compiled=False))
    assert np.array_equal(counts.astype(np.float32), second_order(c))
    for iterations in (1, 2, 3, 20, 41):  # the compiled path stops at a repeat: every parity of what is left
        assert np.array_equal(spectral_scores(counts, iterations, compiled=True), spectral_scores(counts, iterations, compiled=False))


def test_selection_and_support_kernels_give_the_definitions_bits():
    g = np.random.default_rng(2)
    rows = g.integers(0, 6, (40, 300)).astype(np.float32)  # many ties: the lower column must win them
    first = g.integers(0, 300, 40)
    for k in (1, 3, 30, 300):
        assert np.array_equal(top_rows(rows, first, k, compiled=True), top_rows(rows, first, k, compiled=False))
    src, tgt = (a.astype(np.float32) for a in scene(500, 40, seed=3))
    hyps = np.stack([weighted_kabsch(src[i:i + 20].astype(np.float64), tgt[i:i + 20].astype(np.float64), np.ones(20))
                     for i in range(0, 100, 5)] + [rigid(3)])
    got = hypothesis_support(hyps, src, tgt, 0.1, compiled=True)
    assert got.dtype == bool and got.any() and np.array_equal(got, hypothesis_support(hyps, src, tgt, 0.1, compiled=False))
    moved = np.einsum("hij,nj->hni", hyps[:, :3, :3].astype(np.float32), src) + hyps[:, None, :3, 3].astype(np.float32)
    assert np.array_equal(got, np.linalg.norm(moved - tgt[None], axis=-1) < 0.1)  # what numpy's einsum and norm give here


def test_lengths_follow_the_gram_expansion():
    """pairwise_lengths is the Gram expansion with float32 products; where this machine's BLAS
    fuses the multiply-adds of ``P @ P.T`` (x86-64 and ARM kernels do) it is that product's bits."""
    p = np.random.default_rng(1).uniform(-3, 3, (200, 3)).astype(np.float32)
    d = pairwise_lengths(p)
    exact = np.linalg.norm(p[:, None].astype(np.float64) - p[None], axis=-1)
    assert d.dtype == np.float32 and np.abs(d.astype(np.float64) ** 2 - exact**2).max() < 3e-5  # m^2: float32 rounding of |p|^2 up to 27
    g = p @ p.T
    fused = _fma32(p[:, None, 2], p[None, :, 2], _fma32(p[:, None, 1], p[None, :, 1], p[:, None, 0] * p[None, :, 0]))
    if not np.array_equal(g, fused):
        pytest.skip("this BLAS does not fuse the multiply-adds of a 3-term dot product")
    sq = np.einsum("ij,ij->i", p, p)
    assert np.array_equal(d, np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * g, 0)))


def test_compiled_estimate_is_the_numpy_one():
    src, tgt = scene(700, 25, seed=7)
    corr = np.stack([np.arange(700), np.arange(700)], 1)
    ref = sc2_estimate(src, tgt, corr, Sc2Options(), compiled=False)
    got = sc2_estimate(src, tgt, corr, Sc2Options(), compiled=True)
    assert got[0].tobytes() == ref[0].tobytes() and got[1] == ref[1]
    assert rotation_error_deg(got[0], rigid(7)) < 1.0  # and it is the planted pose
