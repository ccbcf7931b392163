"""The describe loop: which path a request takes (the torch-free default, or the torch model),
its input, and the batches rendered on a worker thread while the network runs the previous one;
several clouds go through one such loop (:func:`describe_clouds`)."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..engines import model_file_engine, read_viewpoint_trig
from ..model_file import ModelFile
from ..ops.keypoints import check_keypoints
from ..ops.radii import nearest_other_distance
from ..pointcloud import CloudLike, PointCloud
from ..render.culling import kernels_loaded
from ..render.zbuffer import resolve_backend
from .cached import CachedCloud, cloud_of
from .options import DeadlineExceeded, DescribeOptions, DescribeStats
from .stages import compiled_stages, torch_stages
from .views import frame_radius, view_input

if TYPE_CHECKING:
    from ..checkpoint import LoadedModel
    from ..network import MVDescModel

# keypoints up to which a process that has not loaded the compiled kernels draws in numpy
# instead (cheaper for so few than the kernels' one-off set-up)
NUMPY_KEYPOINTS = 8


def _compiled_cpu_path(opts: DescribeOptions) -> bool:
    """Whether ``opts`` take the default path: the compiled culled renderer on the CPU."""
    return (not opts.exact and str(opts.device) == "cpu"
            and resolve_backend(opts.backend, "cpu") == "numba")


def _torch_free(mf: ModelFile, opts: DescribeOptions):
    """``(engine, viewpoint trig)`` for describing with ``mf`` without torch, on the default path
    (:func:`_compiled_cpu_path`), or None when this machine's caches need torch (:mod:`mvdesc.engines`)."""
    engine = model_file_engine(mf, opts.engine, opts.precision)  # validates engine and precision
    trig = read_viewpoint_trig(mf) if engine is not None else None
    return None if trig is None else (engine, trig)


def describe(
    cloud: CloudLike | CachedCloud,
    keypoints,
    model: MVDescModel | LoadedModel | ModelFile,
    options: DescribeOptions | None = None,
    *,
    progress: bool | None = None,
    stats: DescribeStats | None = None,
    deadline: float | None = None,
    **overrides,
) -> np.ndarray:
    """Descriptors of ``keypoints`` in ``cloud``, one row per keypoint, in keypoint order.

    ``cloud``: a path (PLY/PCD/XYZ/PTS), an (N, 3) array in metres, a :class:`PointCloud`, or a
    :class:`~mvdesc.inference.cached.CachedCloud` (its drawn cloud built once for all calls).
    ``keypoints``: (K,) distinct 0-based indices, at least one
    (:func:`~mvdesc.ops.keypoints.check_keypoints`). ``model``: a torch model, a
    :class:`~mvdesc.checkpoint.LoadedModel`, or a :class:`~mvdesc.model_file.ModelFile` (torch
    is then imported only where :mod:`mvdesc.inference` says). ``options``: a
    :class:`DescribeOptions` (default: the model's input scale, default path); keyword
    ``overrides`` replace its fields (``describe(c, kp, m, radius=0.05)``).

    Default path: the model's canonical sampling (``voxel_size``), normals at the keypoints
    alone, culled rendering (bit-identical images to the whole-cloud renderer), the network
    on the engine :mod:`mvdesc.engines` picks (OpenVINO on CPU when installed, else torch;
    ``precision`` auto: :func:`~mvdesc.engines.resolve_engine`), rendering of the next batch
    overlapped with the network. Every kind of ``model`` gives the same bits. ``model`` is never
    modified (safe to share across threads). ``deadline`` (a ``time.monotonic()`` value) stops
    the work between batches with :class:`DeadlineExceeded`. Returns (K, D) float32 unit vectors.
    """
    opts = options if options is not None else DescribeOptions()
    if overrides:
        unknown = sorted(set(overrides) - set(DescribeOptions.__dataclass_fields__))
        if unknown:
            raise TypeError(f"describe() got unexpected keyword arguments {unknown}")
        opts = replace(opts, **overrides)
    return describe_clouds([(cloud, keypoints)], model, opts, progress=progress, stats=stats, deadline=deadline)[0]


@dataclass
class _Job:
    """One cloud of a :func:`describe_clouds` call: its keypoints, its output rows and, once its
    first batch is drawn, its two stages."""

    cloud: PointCloud
    keypoints: np.ndarray
    out: np.ndarray
    cached: CachedCloud | None = None
    stages: tuple | None = None


def describe_clouds(
    items: Sequence[tuple[CloudLike | CachedCloud, object]],
    model: MVDescModel | LoadedModel | ModelFile,
    options: DescribeOptions | None = None,
    *,
    progress: bool | None = None,
    stats: DescribeStats | None = None,
    deadline: float | None = None,
) -> list[np.ndarray]:
    """:func:`describe` of several ``(cloud, keypoints)`` pairs in one pipeline: one descriptor
    array (K_i, D) float32 per pair, each the same bits :func:`describe` gives it alone.

    Every cloud and its keypoints are checked first; a cloud's renderer input (sampling, normals,
    frames, culling index) is then built on the rendering thread when its first batch is due, so
    preparing the next cloud overlaps the network on the last batches of the one before. Batches
    never span two clouds. ``stats`` accumulates over all of them."""
    opts = options if options is not None else DescribeOptions()
    st = stats if stats is not None else DescribeStats()
    compiled_path = _compiled_cpu_path(opts)
    light = _torch_free(model, opts) if isinstance(model, ModelFile) and compiled_path else None
    dev = None
    if light is not None:
        cfg, (run_net, trig), net = model.cfg, light, None
    else:
        from ..devices import resolve_device
        from ..engines import network_engine

        dev = resolve_device(opts.device)
        if isinstance(model, ModelFile):
            from ..checkpoint import model_of_file

            model = model_of_file(model, dev)
        net = getattr(model, "model", model)  # a LoadedModel's, or the model itself
        engine, precision = ("torch", "fp32") if opts.exact else (opts.engine, opts.precision)
        run_net = network_engine(net, engine, precision, dev)  # validates both before any work
        cfg, trig = net.cfg, None
    voxel = opts.resolved_voxel_size(cfg)
    st.extra.update(engine=run_net.name, precision=run_net.precision, exact=bool(opts.exact), voxel_size=voxel,
                    torch_free=light is not None)
    t0 = time.perf_counter()
    jobs = []
    for cloud, keypoints in items:
        pc = cloud_of(cloud)
        kp = check_keypoints(keypoints, len(pc))
        cached = cloud if isinstance(cloud, CachedCloud) else None
        jobs.append(_Job(pc, kp, np.zeros((len(kp), cfg.net.desc_dim), dtype=np.float32), cached))
    st.prepare_s += time.perf_counter() - t0
    df = cfg.dist_factor if opts.dist_factor is None else float(opts.dist_factor)
    batch_size = opts.batch_size

    def stages_of(job: _Job) -> tuple:
        if job.stages is not None:
            return job.stages
        t = time.perf_counter()
        # a few keypoints in a process without the compiled kernels: numpy (the same bits)
        in_numpy = compiled_path and len(job.keypoints) <= NUMPY_KEYPOINTS and not kernels_loaded()
        radius = cfg.default_radius if opts.radius is None else opts.radius
        drawn = None if job.cached is None else job.cached.drawn(voxel, radius, compiled=not in_numpy)
        vi = view_input(job.cloud, job.keypoints, voxel_size=voxel, radius=radius, knn=opts.knn,
                        sensor_origin=opts.sensor_origin, whole_cloud_normals=opts.exact,
                        frame_radius=frame_radius(cfg, opts.frame, opts.frame_radius), compiled=not in_numpy, drawn=drawn)
        st.extra.update(drawn_points=len(vi.points), renderer="numpy" if in_numpy else "culled" if compiled_path else "torch")
        st.prepare_s += time.perf_counter() - t
        if compiled_path:
            job.stages = compiled_stages(vi, cfg, net, trig, df, batch_size, run_net, st, in_numpy)
        else:
            job.stages = torch_stages(vi, net, dev, df, batch_size, opts.backend, run_net)
        return job.stages

    total = sum(len(job.keypoints) for job in jobs)
    st.keypoints = total
    show = progress if progress is not None else any(len(job.keypoints) >= 500 for job in jobs)
    bar = None
    if show:
        if "IPython" in sys.modules:  # a notebook's widget bar (tqdm.auto also imports asyncio: 25 ms)
            from tqdm.auto import tqdm
        else:
            from tqdm import tqdm

        bar = tqdm(total=total, unit="kp", desc=f"describe {total} keypoints")

    def timed_render(step: tuple[int, int]):
        render = stages_of(jobs[step[0]])[0]
        t = time.perf_counter()
        images = render(step[1])
        st.render_s += time.perf_counter() - t
        return images

    def check_deadline(done: int) -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded(f"describe stopped after {done} of {total} keypoints: time limit reached")

    steps = [(j, a) for j, job in enumerate(jobs) for a in range(0, len(job.keypoints), batch_size)]
    # Overlap: render step i+1 on a worker thread (the compiled kernel releases the GIL) while
    # the network runs step i. The exact path runs the stages one after the other.
    pool = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvdesc-render")
            if not opts.exact and len(steps) > 1 else None)
    done = 0
    try:
        pending = None
        for i, (j, a) in enumerate(steps):
            check_deadline(done)
            images = pending.result() if pending is not None else timed_render((j, a))
            pending = None
            if pool is not None and i + 1 < len(steps):
                pending = pool.submit(timed_render, steps[i + 1])
            t2 = time.perf_counter()
            desc = jobs[j].stages[1](images)
            jobs[j].out[a:a + len(desc)] = desc
            st.network_s += time.perf_counter() - t2
            done += len(desc)
            if bar is not None:
                bar.update(len(desc))
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
    return [job.out for job in jobs]


def warm_up(model: MVDescModel | LoadedModel | ModelFile, options: DescribeOptions | None = None) -> float:
    """Describe a few keypoints of a small generated surface, so that what the first real call
    would pay once is paid now: the compiled rendering kernels load (or compile), the network's
    engine is built (its export read from the disk cache, :mod:`mvdesc.engines`) and compiled;
    and load the scan of the unit check every uploaded cloud gets (:func:`~mvdesc.ops.radii.scale_warning`
    measures with it when its sample does not settle the spacing; a compiled kernel of its own,
    otherwise set up by the first such request). The service runs it before it reports
    ready. Returns the seconds it took."""
    t0 = time.perf_counter()
    g = np.linspace(-0.5, 0.5, 41, dtype=np.float32)
    u, v = np.meshgrid(g, g)
    plane = np.stack([u.ravel(), v.ravel(), np.full(u.size, 1.5, np.float32)], axis=1)
    bump = np.stack([u.ravel() * 0.3, np.full(u.size, 0.2, np.float32), 1.2 + v.ravel() * 0.3], axis=1)
    cloud = np.concatenate([plane, bump])
    # more keypoints than a cold process draws in numpy: the compiled renderer is what must load
    describe(cloud, np.arange(NUMPY_KEYPOINTS + 1) * 97, model, options, progress=False)
    nearest_other_distance(cloud, np.arange(8))
    return time.perf_counter() - t0
