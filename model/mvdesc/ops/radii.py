"""Point radii (how large each point is drawn) and the units check on point spacing."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

RADIUS_NEIGHBOURHOOD = 0.075  # metres, for per-point radii (published preprocessing)


def scale_warning(points: np.ndarray, sample: int = 2000, seed: int = 0) -> str | None:
    """A warning when the point spacing suggests the cloud is not in metres (e.g. millimetres)."""
    from scipy.spatial import cKDTree

    n = points.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(sample, n), replace=False)
    # the tree answers 2000 queries and is thrown away: an unbalanced, uncompacted build is half
    # the cost of the default one (about 45 vs 95 ms for 258k points) and the distances are the same
    tree = cKDTree(points, leafsize=64, balanced_tree=False, compact_nodes=False)
    dist, _ = tree.query(points[idx], k=2)
    spacing = float(np.median(dist[:, 1]))
    if spacing > 1.0:
        return (
            f"median point spacing is {spacing:.3g} units: mvdesc expects metres (indoor RGB-D "
            "fragments have ~0.005 m spacing); if the cloud is in millimetres, divide it by 1000"
        )
    return None


def point_radii(
    points: np.ndarray, radius: float | str = 0.025, neighbourhood: float = RADIUS_NEIGHBOURHOOD, chunk: int = 8192
) -> np.ndarray:
    """World point radii (N,) in metres, before the renderer's radius ratio.

    ``radius`` a number: that constant. ``"per-point"``: half the mean distance from each point
    to its other neighbours within ``neighbourhood`` metres (0 with fewer than one such
    neighbour; such points are not drawn), as in the published preprocessing.
    """
    n = points.shape[0]
    if not isinstance(radius, str):
        r = float(radius)
        if not np.isfinite(r) or r <= 0:
            raise InputError("bad_parameter", f"radius must be a positive number of metres, got {radius!r}")
        return np.full(n, r, dtype=np.float32)
    if radius != "per-point":
        raise InputError("bad_parameter", f"radius must be a number or 'per-point', got {radius!r}")
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    out = np.zeros(n, dtype=np.float32)
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        sub = cKDTree(points[a:b])
        coo = sub.sparse_distance_matrix(tree, neighbourhood, output_type="coo_matrix")
        rows, cols, dist = coo.row, coo.col, coo.data
        other = cols != rows + a  # a point is not its own neighbour (duplicates still count)
        sums = np.bincount(rows[other], weights=dist[other], minlength=b - a)
        counts = np.bincount(rows[other], minlength=b - a)
        ok = counts > 0
        out[a:b][ok] = (0.5 * sums[ok] / counts[ok]).astype(np.float32)
    return out
