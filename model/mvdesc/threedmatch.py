"""3DMatch ground-truth files.

``gt.log``: blocks of a header ``i j n`` and a 4x4 matrix T with ``p_i = T p_j`` (T moves
fragment j into fragment i's frame). ``gt.info``: the same headers, each with a 6x6
information matrix. ``gt_overlap.log``: lines ``i,j,overlap``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _read_blocks(path: str | Path, rows: int) -> dict[tuple[int, int], np.ndarray]:
    lines = [ln.split() for ln in Path(path).read_text().splitlines() if ln.strip()]
    out: dict[tuple[int, int], np.ndarray] = {}
    step = rows + 1
    if len(lines) % step:
        raise ValueError(f"{path}: expected blocks of 1 header + {rows} rows, got {len(lines)} lines")
    for k in range(0, len(lines), step):
        head = lines[k]
        if len(head) < 2:
            raise ValueError(f"{path}: bad header line {' '.join(head)!r}")
        i, j = int(head[0]), int(head[1])
        mat = np.array([[float(v) for v in row] for row in lines[k + 1:k + step]], dtype=np.float64)
        if mat.shape != (rows, rows):
            raise ValueError(f"{path}: block for ({i}, {j}) is not {rows}x{rows}")
        out[(i, j)] = mat
    return out


def read_gt_log(path: str | Path) -> dict[tuple[int, int], np.ndarray]:
    """``{(i, j): T}`` with ``p_i = T p_j``."""
    return _read_blocks(path, 4)


def read_gt_info(path: str | Path) -> dict[tuple[int, int], np.ndarray]:
    """``{(i, j): 6x6 information matrix}``."""
    return _read_blocks(path, 6)


def _write_blocks(path: str | Path, blocks: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    with open(path, "w") as f:
        for (i, j), mat in sorted(blocks.items()):
            f.write(f"{i}\t{j}\t{num_fragments}\n")
            for row in np.asarray(mat, dtype=np.float64):
                f.write("\t".join(f"{v:.10e}" for v in row) + "\n")


def write_gt_log(path: str | Path, transforms: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    """Write ``{(i, j): T}`` in the ``gt.log`` layout."""
    _write_blocks(path, transforms, num_fragments)


def write_gt_info(path: str | Path, infos: dict[tuple[int, int], np.ndarray], num_fragments: int) -> None:
    """Write ``{(i, j): 6x6}`` in the ``gt.info`` layout."""
    _write_blocks(path, infos, num_fragments)


def read_gt_overlap(path: str | Path) -> dict[tuple[int, int], float]:
    """``{(i, j): overlap}`` from ``gt_overlap.log`` (``i,j,overlap`` per line)."""
    out = {}
    for line in Path(path).read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) >= 3:
            out[(int(parts[0]), int(parts[1]))] = float(parts[2])
    return out
