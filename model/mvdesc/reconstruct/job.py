"""``reconstruct``: every fragment of a folder placed in fragment 0's frame. Each fragment is
described once (cached), the candidate pairs registered on an executor (one record per pair,
so a killed run resumes), the successful registrations made a pose graph that Open3D
optimises and prunes, and the poses, edges, a merged cloud and a picture written."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..executors import WorkerSpec, check_executor, make_executor, pin_threads, worker_context
from ..inference import DescribeOptions
from ..ops.keypoints import sample_keypoints
from ..pipeline import DEFAULT_NUM_KEYPOINTS, canonical_voxel
from ..registration import RansacOptions, SuccessRule
from . import outputs, store
from .inputs import Fragment, find_fragments, read_fragments
from .pairs import Candidate, candidate_pairs, mutual_counter
from .posegraph import Edge, free_space_evidence, information, optimise
from .tasks import DescribeItem, PairItem, describe_task, register_task

GRAPH_DISTANCE_FACTOR = 1.4  # Open3D's reconstruction recipe: max_correspondence_distance = 1.4 voxels


class Interrupted(KeyboardInterrupt):
    """The job stopped at a caller's request (``stop``) between two tasks; what finished is on disk."""


@dataclass(frozen=True)
class ReconstructOptions:
    """What a reconstruction computes (all but ``voxel`` are part of its settings' digest).

    ``num_keypoints`` per fragment, sampled with a seed derived from ``seed`` and the fragment's
    index (:func:`fragment_seed`); ``describe`` (None: the defaults; its engine and precision
    are the workers'); ``sequential``: neighbours (i, i+1) are odometry edges, the other pairs
    loop closures (else every pair is a loop closure); ``max_pairs``: at most this many pairs
    (:func:`~mvdesc.reconstruct.pairs.candidate_pairs`); ``ransac``, ``icp``, ``rule``: the
    registration (:func:`~mvdesc.registration.register`'s defaults); ``graph_distance`` (m):
    the information matrices' and the optimisation's correspondence distance (None:
    :data:`GRAPH_DISTANCE_FACTOR` times the canonical voxel); ``edge_prune_threshold`` and
    ``preference_loop_closure``: Open3D's line-process settings; ``voxel`` (m): the merged cloud's grid.
    """

    num_keypoints: int = DEFAULT_NUM_KEYPOINTS
    seed: int = 0
    describe: DescribeOptions | None = None
    sequential: bool = False
    max_pairs: int | None = None
    ransac: RansacOptions = field(default_factory=RansacOptions)
    icp: bool = True
    rule: SuccessRule | None = field(default_factory=SuccessRule)
    graph_distance: float | None = None
    edge_prune_threshold: float = 0.25
    preference_loop_closure: float = 1.0
    voxel: float = 0.02

    def __post_init__(self) -> None:
        def bad(msg: str) -> None:
            raise InputError("bad_parameter", msg)

        if not isinstance(self.num_keypoints, int) or self.num_keypoints < 1:
            bad(f"num_keypoints must be a positive integer, got {self.num_keypoints!r}")
        if self.max_pairs is not None and (not isinstance(self.max_pairs, int) or self.max_pairs < 1):
            bad(f"max_pairs must be a positive integer, got {self.max_pairs!r}")
        if self.graph_distance is not None and not (np.isfinite(self.graph_distance) and self.graph_distance > 0):
            bad(f"graph_distance must be a positive length in metres, got {self.graph_distance!r}")
        if not (0 <= self.edge_prune_threshold <= 1):
            bad(f"edge_prune_threshold must be in [0, 1], got {self.edge_prune_threshold!r}")
        if not (np.isfinite(self.preference_loop_closure) and self.preference_loop_closure > 0):
            bad(f"preference_loop_closure must be positive, got {self.preference_loop_closure!r}")
        if not (np.isfinite(self.voxel) and self.voxel >= 0):
            bad(f"voxel must be a length >= 0 in metres, got {self.voxel!r}")


@dataclass
class ReconstructResult:
    """What :func:`reconstruct` found and wrote: ``poses`` {k: (4, 4) float64, fragment k into
    fragment 0's frame} of the placed fragments, ``unplaced`` {k: why}, ``edges`` (one dict
    per pair tried and per extra edge, as in ``edges.json``), the ``fragments``, the
    ``summary`` (``reconstruction.json``), the settings' ``digest`` and the ``files`` written."""

    poses: dict[int, np.ndarray]
    unplaced: dict[int, str]
    edges: list[dict]
    fragments: list[Fragment]
    summary: dict
    digest: str
    files: dict[str, Path]


def fragment_seed(seed: int, index: int) -> int:
    """The keypoint seed of fragment ``index`` in a run seeded ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def _extra_edges(extra, n: int) -> list[tuple[int, int, np.ndarray, np.ndarray | None]]:
    out = []
    for e in extra or ():
        if len(e) != 4:
            raise InputError("bad_parameter", "each extra edge is (i, j, pose 4x4, information 6x6 or None)")
        i, j, pose, info = e
        pose = np.asarray(pose, dtype=np.float64)
        if not (0 <= int(i) < n and 0 <= int(j) < n and int(i) != int(j)) or pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise InputError("bad_parameter", f"extra edge ({i}, {j}): indices of two fragments and a finite 4x4 pose")
        info = None if info is None else np.asarray(info, dtype=np.float64).reshape(6, 6)
        out.append((int(i), int(j), pose, info))
    return out


def reconstruct(
    fragments: str | Path | Sequence[str | Path],
    out: str | Path,
    options: ReconstructOptions | None = None,
    *,
    checkpoint: str | None = None,
    executor: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    cache_dir: str | Path | None = None,
    extra_edges: Sequence[tuple] | None = None,
    progress: bool | None = None,
    log: Callable[[str], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> ReconstructResult:
    """Place every fragment of ``fragments`` (a folder: ``cloud_bin_<k>`` files by ``k``, else
    every cloud file by name; or a list of files) in fragment 0's frame, writing into ``out``:
    ``trajectory.log``, ``edges.json``, ``reconstruction.json``, ``merged.ply``, ``topdown.png``,
    ``settings.json``, the per-pair records (``pairs/``) and, unless ``cache_dir`` is given, the
    descriptor cache (``cache/``).

    Every input is read and checked before anything is written (InputError: ``no_fragments``,
    ``too_few_fragments``, ``mixed_units``, a reader's code, a checkpoint's). A rerun with the
    same settings into the same ``out`` skips the fragments described and the pairs registered;
    other settings are refused (``out_settings_differ``). ``executor`` / ``workers`` (None:
    the CPU count) / ``ray_address``: :func:`~mvdesc.executors.make_executor`; the results do
    not depend on them. ``extra_edges``: (i, j, pose moving j into i, 6x6 information or None
    to compute it) added as loop closures (planted edges, for tests and benchmarks).
    ``progress``: a bar over the pairs on stderr (None: when stderr is a terminal); ``log``
    receives one line per stage; ``stop`` is asked after every finished task and, when it says
    True, the job raises :class:`Interrupted` (the workers stopped, every finished task kept)."""
    t_start = time.perf_counter()
    opts = options or ReconstructOptions()
    say = log or (lambda _msg: None)

    def check_stop() -> None:
        if stop is not None and stop():
            raise Interrupted("stopped on request; the same call resumes")
    dopts = opts.describe or DescribeOptions()
    if workers is None:
        import os

        workers = os.cpu_count() or 1
    spec = WorkerSpec(checkpoint=None if checkpoint is None else str(checkpoint), engine=dopts.engine,
                      precision=dopts.precision, threads=1)
    check_executor(executor, workers, spec)
    # -- every input checked before anything is written
    paths = find_fragments(fragments if isinstance(fragments, (str, Path)) else list(fragments))
    frags, warnings = read_fragments(paths)
    for w in warnings:
        say(f"warning: {w}")
    n = len(frags)
    extra = _extra_edges(extra_edges, n)
    model = worker_context(spec).model
    voxel = canonical_voxel(model, dopts)
    graph_distance = opts.graph_distance or GRAPH_DISTANCE_FACTOR * voxel
    keypoints = [sample_keypoints(f.num_points, opts.num_keypoints, fragment_seed(opts.seed, f.index)) for f in frags]
    for f, kp in zip(frags, keypoints):
        if len(kp) < opts.num_keypoints:
            say(f"warning: {f.path}: {f.num_points} points, fewer than {opts.num_keypoints} keypoints: all are described")
    settings = {
        "fragments": [[f.name, f.sha256] for f in frags], "model_sha256": model.sha256, "describe": dopts,
        "num_keypoints": opts.num_keypoints, "seed": opts.seed, "sequential": opts.sequential, "max_pairs": opts.max_pairs,
        "ransac": opts.ransac, "icp": opts.icp, "rule": opts.rule, "graph_distance": graph_distance,
        "edge_prune_threshold": opts.edge_prune_threshold, "preference_loop_closure": opts.preference_loop_closure,
        "extra_edges": [[i, j, p, inf] for i, j, p, inf in extra], "versions": store.versions(),
    }
    out = Path(out)
    cache_root = Path(cache_dir) if cache_dir is not None else out / "cache"
    digest = store.claim_out(out, settings)
    timing: dict[str, float] = {"validate_s": time.perf_counter() - t_start}
    counts: dict[str, int] = {}
    with make_executor(executor, workers, spec, ray_address) as ex:
        # -- describe each fragment once
        t0 = time.perf_counter()
        keys = [store.descriptor_key(model.sha256, dopts, f.sha256, kp) for f, kp in zip(frags, keypoints)]
        cache_paths = [store.descriptor_path(cache_root, k) for k in keys]
        todo = [DescribeItem(f.index, f.path, kp, dopts, str(p), k)
                for f, kp, p, k in zip(frags, keypoints, cache_paths, keys) if store.load_descriptors(p, k) is None]
        say(f"describing {len(todo)} of {n} fragments ({n - len(todo)} cached) on {ex.workers} {executor} worker(s)")
        for _ in ex.imap(describe_task, todo):
            check_stop()
        check_stop()
        counts.update(described=len(todo), descriptors_cached=n - len(todo))
        timing["describe_s"] = time.perf_counter() - t0
        # -- candidate pairs, then each registered once
        t0 = time.perf_counter()
        counter = mutual_counter(lambda k: store.load_descriptors(cache_paths[k])[1])
        cands = candidate_pairs(n, opts.sequential, opts.max_pairs, counter)
        records: dict[tuple[int, int], dict] = {}
        items = []
        for c in cands:
            path = store.pair_path(out, digest, c.i, c.j)
            rec = store.load_pair(path)
            if rec is not None and (rec.get("i"), rec.get("j")) == (c.i, c.j):
                records[(c.i, c.j)] = rec
                continue
            items.append(PairItem(c.i, c.j, frags[c.i].path, frags[c.j].path, str(cache_paths[c.i]), str(cache_paths[c.j]),
                                  opts.ransac, opts.icp, opts.rule, voxel, dopts.sensor_origin, graph_distance, str(path)))
        say(f"registering {len(items)} of {len(cands)} pairs ({len(records)} done before)")
        bar = _bar(progress, len(cands), len(records))
        try:
            for k, rec in ex.imap(register_task, items):
                records[(items[k].i, items[k].j)] = rec
                if bar is not None:
                    bar.update(1)
                check_stop()
        finally:
            if bar is not None:
                bar.close()
        counts.update(pairs=len(cands), pairs_registered=len(items), pairs_resumed=len(cands) - len(items),
                      pairs_not_selected=n * (n - 1) // 2 - len(cands))
        timing["pairs_s"] = time.perf_counter() - t0
    # -- the pose graph
    t0 = time.perf_counter()
    samples: dict[int, np.ndarray] = {}  # canonical samples read in this process, each once

    def sample(k: int) -> np.ndarray:
        if k not in samples:
            samples[k] = _sample(frags[k].path, voxel)
        return samples[k]

    edges, rows = _graph_edges(cands, records, extra, sample, graph_distance)
    restore = pin_threads(1)  # Open3D's optimisation sums in thread order
    try:
        graph = optimise(n, edges, graph_distance, opts.edge_prune_threshold, opts.preference_loop_closure,
                         evidence=free_space_evidence(sample, dopts.sensor_origin))
    finally:
        restore()
    for row, e in rows:
        row["in_tree"] = graph.in_tree[e] if e is not None else False
        row["kept"] = graph.kept[e] if e is not None else None
    timing["graph_s"] = time.perf_counter() - t0
    table = [row for row, _ in rows]
    counts.update(fragments=n, placed=len(graph.poses), unplaced=len(graph.unplaced),
                  successful=sum(r["success"] for r in table if r["kind"] != "planted"), edges_in_graph=sum(r["kept"] is not None for r in table),
                  kept=sum(r["kept"] is True for r in table), pruned=sum(r["kept"] is False for r in table))
    say(f"placed {counts['placed']} of {n} fragments; {counts['successful']} of {counts['pairs']} pairs registered, "
        f"{counts['kept']} edges kept and {counts['pruned']} pruned by the optimisation")
    # -- outputs
    t0 = time.perf_counter()
    files = {"trajectory": out / outputs.TRAJECTORY, "edges": out / outputs.EDGES, "summary": out / outputs.SUMMARY,
             "merged": out / outputs.MERGED, "topdown": out / outputs.TOPDOWN}
    outputs.write_trajectory(files["trajectory"], graph.poses, n)
    outputs.write_json(files["edges"], table)
    from ..io import read_cloud

    clouds = {k: read_cloud(frags[k].path).points for k in graph.poses}
    pts, cols = outputs.merged_cloud(clouds, graph.poses, opts.voxel)
    outputs.write_merged(files["merged"], pts, cols)
    outputs.write_topdown(files["topdown"], pts, cols, graph.poses,
                          f"{counts['placed']} of {n} fragments placed, {counts['kept']} edges kept, {counts['pruned']} pruned")
    timing["write_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    summary = {
        "fragments_dir": str(fragments) if isinstance(fragments, (str, Path)) else None,
        "fragments": [{"index": f.index, "path": f.path, "points": f.num_points, "keypoints": int(len(kp)),
                       "placed": f.index in graph.poses, "unplaced": graph.unplaced.get(f.index)} for f, kp in zip(frags, keypoints)],
        "placed": sorted(graph.poses), "unplaced": graph.unplaced, "counts": counts, "timing_s": timing,
        "settings": settings, "digest": digest, "model": getattr(model, "model_id", None), "executor": executor,
        "workers": workers, "voxel": opts.voxel, "canonical_voxel": voxel, "warnings": warnings,
        "graph_alternatives": graph.alternatives,
    }
    outputs.write_json(files["summary"], summary)
    return ReconstructResult(graph.poses, graph.unplaced, table, frags, store.jsonable(summary), digest, files)


def _bar(progress: bool | None, total: int, initial: int):
    show = sys.stderr.isatty() if progress is None else progress
    if not show or total == 0:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="pair", desc="pairs", file=sys.stderr, dynamic_ncols=True)


def _sample(path: str, voxel: float) -> np.ndarray:
    """A fragment's canonical sample (N, 3) metres, as registration uses it."""
    from ..io import read_cloud
    from ..ops.sampling import voxel_centroids

    return voxel_centroids(read_cloud(path).points, voxel)


def _graph_edges(cands: list[Candidate], records: dict, extra: list, sample: Callable[[int], np.ndarray],
                 graph_distance: float) -> tuple[list[Edge], list[tuple[dict, int | None]]]:
    """The pose graph's edges (successful pairs, then the extra ones; ``sample(k)``: fragment k's
    canonical sample, for an extra edge given without information) and one table row per pair
    tried and per extra edge, each with its edge's position (None: no edge)."""
    edges: list[Edge] = []
    rows: list[tuple[dict, int | None]] = []
    for c in cands:
        rec = records[(c.i, c.j)]
        ev = rec.get("evidence") or {}
        row = {"i": c.i, "j": c.j, "kind": "odometry" if c.odometry else "loop", "success": bool(rec["success"]),
               "reason": rec.get("reason"), "message": rec.get("message", ""), "pose": rec["transformation"],
               "transform_source": rec.get("transform_source"), "confidence": rec.get("confidence"),
               "num_inliers": rec.get("num_inliers"), "num_correspondences": rec.get("num_correspondences"),
               "fitness": rec.get("fitness"), "inlier_rmse": rec.get("inlier_rmse"), "overlap": ev.get("overlap"),
               "free_space": ev.get("free_space"), "mutual_matches": c.mutual}
        e = None
        if rec["success"]:
            e = len(edges)
            edges.append(Edge(c.i, c.j, np.asarray(rec["transformation"], dtype=np.float64),
                              np.asarray(rec["information"], dtype=np.float64), c.odometry,
                              float(rec.get("confidence") or 0.0), int(rec.get("num_inliers") or 0)))
        rows.append((row, e))
    for i, j, pose, info in extra:
        if info is None:
            info = information(sample(j), sample(i), pose, graph_distance)
        rows.append(({"i": i, "j": j, "kind": "planted", "success": True, "reason": None, "message": "an extra edge",
                      "pose": pose.tolist()}, len(edges)))
        edges.append(Edge(i, j, pose, info, odometry=False, planted=True))
    return edges, rows
