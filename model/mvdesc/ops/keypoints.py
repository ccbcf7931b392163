"""Keypoints: 0-based indices into a cloud's points. The one keypoint rule (:func:`check_keypoints`),
de-duplication and seeded sampling."""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def check_keypoints(indices, n_points: int, what: str = "keypoints") -> np.ndarray:
    """The one keypoint rule (CLI, library, evaluation, service): a non-empty 1-D list of
    distinct 0-based integer indices into a cloud of ``n_points``. Whole-valued floats are
    accepted; Python ints beyond int64 are range errors. Returns int64 (K,).

    Codes: ``keypoints_bad_shape``, ``keypoints_empty``, ``keypoints_bad_dtype``,
    ``keypoint_out_of_range``, ``keypoint_duplicate``; messages start with ``what``."""
    arr = np.asarray(indices)
    if arr.dtype == object and arr.ndim == 1:  # Python ints too large for int64 (e.g. from JSON)
        if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in arr):
            i = next((i for i, v in enumerate(arr) if not 0 <= v < n_points), None)
            if i is not None:
                bad = sum(1 for v in arr if not 0 <= v < n_points)
                raise InputError("keypoint_out_of_range", f"{what}: {bad} indices are outside [0, {n_points - 1}] "
                                                          f"(first: {what}[{i}] = {arr[i]})")
            arr = arr.astype(np.int64)
    if arr.ndim != 1:
        raise InputError("keypoints_bad_shape", f"{what}: keypoints must be a 1-D list of indices, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError("keypoints_empty", f"{what}: the keypoint list is empty (give at least one point index)")
    if not np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_:
        if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise InputError("keypoints_bad_dtype", f"{what}: keypoints must be integers, got {arr.dtype}")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= n_points)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(
            "keypoint_out_of_range",
            f"{what}: {int(bad.sum())} indices are outside [0, {n_points - 1}] (first: {what}[{i}] = {int(arr[i])})",
        )
    uniq, counts = np.unique(arr, return_counts=True)
    if (counts > 1).any():
        value = int(uniq[counts > 1][0])
        where = np.flatnonzero(arr == value)[:2]
        raise InputError("keypoint_duplicate", f"{what}: index {value} appears {int(counts[counts > 1][0])} times "
                                               f"({what}[{where[0]}] and [{where[1]}]); "
                                               f"{int((counts - 1).sum())} repeats in all: give each index once")
    return arr


def unique_keypoints(indices) -> np.ndarray:
    """``indices`` without repeats, first occurrences in their order (e.g. for keypoint files
    that list a point twice, as some 3DMatch keypoint files do). (K',) int64."""
    arr = np.asarray(indices, dtype=np.int64).reshape(-1)
    return arr[np.sort(np.unique(arr, return_index=True)[1])]


def sample_keypoints(n_points: int, count: int, seed: int = 0) -> np.ndarray:
    """``min(count, n_points)`` distinct random indices (seeded), sorted. (K,) int64.
    See :func:`sample_warning` for the message when fewer than ``count`` are possible."""
    if count < 1:
        raise InputError("bad_parameter", "the number of keypoints must be at least 1")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n_points, size=min(count, n_points), replace=False)).astype(np.int64)


def sample_warning(n_points: int, count: int, what: str = "cloud") -> str | None:
    """The warning for asking :func:`sample_keypoints` for more keypoints than the cloud has."""
    if count <= n_points:
        return None
    return f"{what}: {count} keypoints were requested but the cloud has only {n_points} points; all {n_points} are used"
