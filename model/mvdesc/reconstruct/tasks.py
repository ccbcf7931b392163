"""The two tasks a reconstruction runs on an executor (module-level, so any worker can run
them): describe one fragment into the descriptor cache, and register one pair of fragments from
the cached descriptors. Each task writes its own result file atomically, so a run killed at any
point keeps every finished task."""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..executors import WorkerContext
from ..inference import DescribeOptions
from ..registration import IcpOptions, RansacOptions, SuccessRule
from . import store

SCRATCH_FRAGMENTS = 4  # fragments (and their descriptors) a worker keeps between pairs


@dataclass(frozen=True)
class DescribeItem:
    """Describe fragment ``index`` (file ``path``) at ``keypoints`` (K,) into ``cache_path``
    (its cache ``key``)."""

    index: int
    path: str
    keypoints: np.ndarray
    options: DescribeOptions
    cache_path: str
    key: dict


@dataclass(frozen=True)
class PairItem:
    """Register fragment ``j`` (source, file ``path_j``, descriptors ``desc_j``) onto fragment
    ``i`` (target): the pose maps j into i's frame. The record goes to ``record_path``."""

    i: int
    j: int
    path_i: str
    path_j: str
    desc_i: str
    desc_j: str
    ransac: RansacOptions
    icp: bool
    rule: SuccessRule | None
    voxel: float
    sensor_origin: tuple[float, float, float]
    graph_distance: float
    record_path: str


def describe_task(ctx: WorkerContext, item: DescribeItem) -> dict:
    """Describe one fragment through the library's one path
    (:func:`~mvdesc.pipeline.describe_cloud`) and write its cache entry; returns the index,
    the keypoint count and the seconds."""
    from ..io import read_cloud
    from ..pipeline import describe_cloud

    t0 = time.perf_counter()
    pc = read_cloud(item.path)
    desc, prep = describe_cloud(pc, ctx.model, item.options, keypoints=item.keypoints, progress=False)
    store.save_descriptors(item.cache_path, item.key, prep.keypoints, desc)
    return {"index": item.index, "keypoints": int(len(prep.keypoints)), "seconds": time.perf_counter() - t0}


def _scratch(ctx: WorkerContext, name: str, key: str, load):
    """``load()`` kept in the worker's scratch under ``name`` (the last few keys)."""
    cache: OrderedDict = ctx.scratch.setdefault(name, OrderedDict())
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = cache[key] = load()
    while len(cache) > SCRATCH_FRAGMENTS:
        cache.popitem(last=False)
    return value


def _descriptors(path: str) -> tuple[np.ndarray, np.ndarray]:
    found = store.load_descriptors(path)
    if found is None:
        raise InputError("cache_unreadable", f"{path}: the fragment's descriptors are missing or do not read")
    return found


def register_task(ctx: WorkerContext, item: PairItem) -> dict:
    """Register one pair with the library's one path (:func:`~mvdesc.registration.register`:
    the estimator, ICP on the canonical samples, the success rule) and write its record: the
    registration's summary plus ``i``, ``j``, the seconds and, for a success, the edge's 6x6
    ``information`` (:func:`~mvdesc.reconstruct.posegraph.information` of the canonical samples
    at ``graph_distance``)."""
    from ..io import read_cloud
    from ..registration import register

    t0 = time.perf_counter()
    tgt = _scratch(ctx, "clouds", item.path_i, lambda: read_cloud(item.path_i))
    src = _scratch(ctx, "clouds", item.path_j, lambda: read_cloud(item.path_j))
    kp_i, d_i = _scratch(ctx, "descriptors", item.desc_i, lambda: _descriptors(item.desc_i))
    kp_j, d_j = _scratch(ctx, "descriptors", item.desc_j, lambda: _descriptors(item.desc_j))
    icp = IcpOptions(distance=item.ransac.distance, voxel=item.voxel) if item.icp else None
    result = register(src.points[kp_j], tgt.points[kp_i], d_j, d_i, item.ransac, icp, source_cloud=src.points,
                      target_cloud=tgt.points, target_normals=tgt.normals, rule=item.rule, voxel=item.voxel,
                      sensor_origin=item.sensor_origin)
    record = {"i": item.i, "j": item.j, **result.summary(), "timing_s": dict(result.timing_s)}
    if result.success:
        from ..ops.sampling import voxel_centroids
        from .posegraph import information

        sample_i = _scratch(ctx, "samples", item.path_i, lambda: voxel_centroids(tgt.points, item.voxel))
        sample_j = _scratch(ctx, "samples", item.path_j, lambda: voxel_centroids(src.points, item.voxel))
        record["information"] = information(sample_j, sample_i, result.transformation, item.graph_distance).tolist()
    record["seconds"] = time.perf_counter() - t0
    store.save_pair(item.record_path, record)
    return record
