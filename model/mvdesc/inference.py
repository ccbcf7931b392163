"""The one inference path: ``describe(cloud, keypoints, model) -> (K, D) float32``.

Used by the CLI, the evaluation, the service and the tests.

Its default path on the CPU needs no torch: the cameras are built in numpy
(:mod:`mvdesc.render.numpy_cameras`, torch's bits), the compiled culled renderer draws them
(:func:`~mvdesc.render.culling.render_culled_np`) and the network runs on OpenVINO. Given a
:class:`~mvdesc.model_file.ModelFile` (a checkpoint read without torch: what ``mvdesc describe``
loads) that path imports torch only when it must: another engine, device or backend, the
reference path, or a network not exported yet (the export, and the viewpoints' trigonometry
that torch computes, are kept in the disk cache by the first run, :mod:`mvdesc.engines`).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ._open3d import open3d
from .config import FRAMES, ModelConfig
from .engines import ENGINES, PRECISIONS, model_file_engine, read_viewpoint_trig
from .errors import InputError
from .io import as_cloud
from .model_file import ModelFile
from .ops.frames import tangent_axes
from .ops.keypoints import check_keypoints
from .ops.neighbours import NeighbourSearch
from .ops.normals import DEFAULT_KNN, normals_near, with_normals
from .ops.radii import point_radii, scale_warning
from .ops.sampling import voxel_centroids
from .pointcloud import CloudLike, PointCloud
from .render.culling import build_index, kernels_loaded, render_culled_np
from .render.numpy_cameras import camera_matrices, eye_positions
from .render.numpy_raster import render_points_np
from .render.zbuffer import BACKENDS, resolve_backend

if TYPE_CHECKING:
    from .checkpoint import LoadedModel
    from .network import MVDescModel

__all__ = ["DescribeOptions", "DescribeStats", "DeadlineExceeded", "ViewInput", "describe", "view_input", "warm_up",
           "ENGINES", "PRECISIONS"]

DEFAULT_BATCH = 32
# keypoints up to which a process that has not loaded the compiled kernels draws in numpy instead
# (measured on cloud_bin_0 at 2.5 cm: about 30-50 ms per keypoint in numpy, against 0.5-0.9 s
# of numba set-up on its first compiled call; README, speed section)
NUMPY_KEYPOINTS = 8


class DeadlineExceeded(TimeoutError):
    """``describe`` passed its ``deadline`` (checked between batches)."""


def _bad(message: str) -> None:
    raise InputError("bad_parameter", message)


def parse_radius(text: str | None, name: str = "radius") -> float | str | None:
    """The point radius as a user writes it (CLI flag or form field): None (the model's),
    ``"per-point"``, or a positive number of metres. ``InputError`` ``bad_parameter`` else."""
    if text is None or text == "per-point":
        return text
    try:
        r = float(text)
    except (TypeError, ValueError):
        r = float("nan")
    if not (math.isfinite(r) and r > 0):
        _bad(f"{name} must be a positive number of metres or 'per-point', got {text!r}")
    return r


def parse_origin(text: str | None, name: str = "sensor_origin") -> tuple[float, float, float]:
    """A point in metres as a user writes it: ``"x,y,z"`` or a JSON array ``"[x, y, z]"`` of
    three finite numbers; None is the origin. ``InputError`` ``bad_parameter`` else."""
    if text is None:
        return (0.0, 0.0, 0.0)
    body = text.strip()
    if body.startswith("[") and body.endswith("]"):
        body = body[1:-1]
    try:
        xyz = tuple(float(v) for v in body.split(","))
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(math.isfinite(c) for c in xyz):
        _bad(f"{name} must be three finite numbers in metres, 'x,y,z' or [x, y, z], got {text!r}")
    return xyz  # type: ignore[return-value]


@dataclass(frozen=True)
class DescribeOptions:
    """How :func:`describe` turns a cloud into descriptors; checked once, on construction
    (``InputError`` ``bad_parameter``). The same object travels from the CLI, the service, the
    evaluation and training's validation into :func:`describe`.

    Input scale (None: the model's own, from its checkpoint):
      ``radius``: point radius in metres, or ``"per-point"``;
      ``dist_factor``: viewpoint distance multiplier (1 indoors, 3 for outdoor scans);
      ``voxel_size``: canonical input sampling in metres (:mod:`mvdesc.ops.sampling`; 0: none).
    Normals (clouds without their own): ``knn`` neighbours, facing ``sensor_origin`` (metres).
    Keypoint frame (None: the one the model was trained in, ``ModelConfig.frame`` /
      ``frame_radius``): ``frame`` ``"up"`` (the checkpoint's up vector in the cloud's frame: for
      upright scans) or ``"local"`` (each keypoint's own tangent axis,
      :func:`~mvdesc.ops.frames.tangent_axes` of the drawn points within ``frame_radius`` metres:
      the same descriptor however the cloud is turned, for scans that are not upright).
    Execution: ``batch_size`` keypoints per network call; ``device`` ``cpu``/``cuda``;
      ``engine`` ``auto``/``torch``/``openvino`` and ``precision`` ``auto``/``fp32``/``bf16``
      (:mod:`mvdesc.engines`); ``backend`` the rasteriser (``auto``, see
      :func:`~mvdesc.render.zbuffer.resolve_backend`).
    ``exact``: the reference path -- no sampling, normals of the whole cloud, whole-cloud
      rendering, torch fp32, one batch after the other; engine, precision and voxel_size must
      then be left unset.
    """

    radius: float | str | None = None
    dist_factor: float | None = None
    voxel_size: float | None = None
    knn: int = DEFAULT_KNN
    sensor_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    batch_size: int = DEFAULT_BATCH
    device: str = "cpu"
    engine: str = "auto"
    precision: str = "auto"
    backend: str = "auto"
    exact: bool = False
    frame: str | None = None
    frame_radius: float | None = None

    def __post_init__(self) -> None:
        r = self.radius
        if isinstance(r, str):
            if r != "per-point":
                _bad(f"radius must be a number of metres or 'per-point', got {r!r}")
        elif r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            _bad(f"radius must be a positive number of metres, got {r!r}")
        df = self.dist_factor
        if df is not None and not (isinstance(df, (int, float)) and math.isfinite(df) and df > 0):
            _bad(f"dist_factor must be a positive number, got {df!r}")
        v = self.voxel_size
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            _bad(f"voxel_size must be a length >= 0 in metres, got {v!r}")
        if not isinstance(self.knn, int) or isinstance(self.knn, bool) or self.knn < 3:
            _bad(f"knn must be an integer of at least 3, got {self.knn!r}")
        try:
            origin = tuple(float(c) for c in self.sensor_origin)
        except (TypeError, ValueError):
            origin = ()
        if len(origin) != 3 or not all(math.isfinite(c) for c in origin):
            _bad(f"sensor_origin must be three finite numbers (metres), got {self.sensor_origin!r}")
        object.__setattr__(self, "sensor_origin", origin)
        if not isinstance(self.batch_size, int) or self.batch_size < 1:
            _bad("batch_size must be >= 1")
        if self.engine not in ENGINES:
            _bad(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if self.precision not in PRECISIONS:
            _bad(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.backend not in BACKENDS:
            _bad(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.exact and (self.engine not in ("auto", "torch") or self.precision not in ("auto", "fp32")):
            _bad("exact=True is the torch fp32 path: leave engine and precision at auto")
        if self.exact and self.voxel_size:
            _bad("exact=True draws the cloud as given: leave voxel_size unset")
        if self.frame is not None and self.frame not in FRAMES:
            _bad(f"frame must be one of {FRAMES}, got {self.frame!r}")
        fr = self.frame_radius
        if fr is not None and not (isinstance(fr, (int, float)) and not isinstance(fr, bool)
                                   and math.isfinite(fr) and fr > 0):
            _bad(f"frame_radius must be a positive number of metres, got {fr!r}")

    def resolved_voxel_size(self, cfg: ModelConfig) -> float:
        """The canonical sampling (metres; 0: the cloud as given) that :func:`describe` draws a
        model of config ``cfg`` at: none for ``exact``, else ``voxel_size``, else the model's."""
        if self.exact:
            return 0.0
        return float(cfg.voxel_size if self.voxel_size is None else self.voxel_size)


@dataclass
class DescribeStats:
    """Wall-clock seconds spent in each stage of :func:`describe`.

    ``prepare_s``: reading, validation, sampling, normals, radii; ``index_s``: building the culling
    index; ``render_s`` and ``network_s``: the two stages' own time (they overlap in the
    default path, so their sum can exceed the wall time); ``extra``: engine, precision, the
    sampled cloud's size, ``torch_free`` (the checkpoint was a ModelFile and torch was not
    needed) and ``renderer`` (``culled``: the compiled culled renderer; ``numpy``: a few
    keypoints drawn in numpy in a process without the compiled kernels; ``torch``: the torch
    renderer module of the reference path, the torch rasteriser or CUDA)."""

    prepare_s: float = 0.0
    render_s: float = 0.0
    network_s: float = 0.0
    keypoints: int = 0
    index_s: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ViewInput:
    """What the renderer draws for K keypoints: the drawn cloud ``points`` (M, 3) float32
    metres (the canonical sample of the cloud, or the cloud itself), its world point radii
    ``radii`` (M,) float32 metres (before the renderer's radius ratio), and the keypoints'
    ``centres`` (K, 3) and unit ``normals`` (K, 3) float32 (facing the sensor)."""

    points: np.ndarray
    radii: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    ups: np.ndarray | None = None


def frame_radius(cfg: ModelConfig, frame: str | None = None, radius: float | None = None) -> float | None:
    """:func:`view_input`'s ``frame_radius`` for a model of config ``cfg``: the local frame's
    neighbourhood in metres, None for the up frame. ``frame`` / ``radius``: a request's choice
    (None: the model's own, the frame it was trained in)."""
    frame = cfg.frame if frame is None else frame
    if frame != "local":
        return None
    return cfg.frame_radius if radius is None else float(radius)


def view_input(cloud: PointCloud, keypoints: np.ndarray, *, voxel_size: float, radius: float | str,
               knn: int = DEFAULT_KNN, sensor_origin=(0.0, 0.0, 0.0), whole_cloud_normals: bool = False,
               frame_radius: float | None = None, compiled: bool = True) -> ViewInput:
    """The renderer's input for ``keypoints`` (K,) (checked indices) of ``cloud``; the one
    function :func:`describe` and training use.

    The drawn cloud is :func:`~mvdesc.ops.sampling.voxel_centroids` of the points at
    ``voxel_size`` (0: the points as given). Each keypoint is drawn at its own position. Its
    normal is the cloud's own when the cloud has normals; else the PCA normal of the ``knn``
    drawn points nearest to it, facing ``sensor_origin`` (with no sampling, exactly the normal
    :func:`~mvdesc.ops.normals.estimate_normals` gives that point). ``whole_cloud_normals`` estimates
    every point's normal first (the reference path; needs ``voxel_size`` 0). ``frame_radius``
    (metres): also each keypoint's own frame reference ``ups`` (K, 3) float32,
    :func:`~mvdesc.ops.frames.tangent_axes` of the drawn points (None: the checkpoint's up).
    ``compiled`` False samples with the numpy path (the same bits, no numba set-up)."""
    kp = np.asarray(keypoints, dtype=np.int64)
    centres = np.ascontiguousarray(cloud.points[kp], dtype=np.float32)
    drawn = voxel_centroids(cloud.points, voxel_size, compiled=compiled) if voxel_size > 0 else cloud.points
    # one search of the drawn points for both the normals and the frames
    tree = NeighbourSearch(drawn)
    if whole_cloud_normals:
        if voxel_size > 0:
            raise ValueError("whole-cloud normals are the unsampled reference path")
        normals = with_normals(cloud, knn=knn, sensor_origin=sensor_origin).normals[kp]
    elif cloud.normals is not None:
        normals = cloud.normals[kp]
    else:
        normals = normals_near(drawn, centres, knn, sensor_origin, tree=tree)
    normals = np.ascontiguousarray(normals, dtype=np.float32)
    ups = None if frame_radius is None else tangent_axes(drawn, centres, normals, frame_radius, tree=tree)
    return ViewInput(np.ascontiguousarray(drawn, dtype=np.float32), point_radii(drawn, radius), centres, normals, ups)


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
    cloud: CloudLike,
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

    ``cloud``: a path (PLY/PCD/XYZ/PTS), an (N, 3) array in metres or a :class:`PointCloud`.
    ``keypoints``: (K,) distinct 0-based indices, at least one
    (:func:`~mvdesc.ops.keypoints.check_keypoints`). ``model``: a torch model, a
    :class:`~mvdesc.checkpoint.LoadedModel`, or a :class:`~mvdesc.model_file.ModelFile` (torch
    is then imported only where the module docstring says). ``options``: a
    :class:`DescribeOptions` (default: the model's input scale, default path); keyword
    ``overrides`` replace its fields (``describe(c, kp, m, radius=0.05)``).

    Default path: the model's canonical sampling (``voxel_size``), normals at the keypoints
    alone, culled rendering (bit-identical images to the whole-cloud renderer), the network
    on the fastest engine that meets the fidelity bar (:mod:`mvdesc.engines`: OpenVINO fp32 on
    CPU when installed, else torch fp32; bf16 is opt-in), rendering of the next batch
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
    st = stats if stats is not None else DescribeStats()
    compiled_path = _compiled_cpu_path(opts)
    light = _torch_free(model, opts) if isinstance(model, ModelFile) and compiled_path else None
    if light is not None:
        cfg, (run_net, trig), net = model.cfg, light, None
    else:
        from .devices import resolve_device
        from .engines import network_engine

        dev = resolve_device(opts.device)
        if isinstance(model, ModelFile):
            from .checkpoint import model_of_file

            model = model_of_file(model, dev)
        net = getattr(model, "model", model)  # a LoadedModel's, or the model itself
        engine, precision = ("torch", "fp32") if opts.exact else (opts.engine, opts.precision)
        run_net = network_engine(net, engine, precision, dev)  # validates both before any work
        cfg, trig = net.cfg, None
    voxel = opts.resolved_voxel_size(cfg)
    st.extra.update(engine=run_net.name, precision=run_net.precision, exact=bool(opts.exact), voxel_size=voxel,
                    torch_free=light is not None)
    t0 = time.perf_counter()
    pc = as_cloud(cloud)
    kp = check_keypoints(keypoints, len(pc))
    # a few keypoints in a process without the compiled kernels: numpy (the same bits)
    in_numpy = compiled_path and len(kp) <= NUMPY_KEYPOINTS and not kernels_loaded()
    vi = view_input(pc, kp, voxel_size=voxel, radius=cfg.default_radius if opts.radius is None else opts.radius,
                    knn=opts.knn, sensor_origin=opts.sensor_origin, whole_cloud_normals=opts.exact,
                    frame_radius=frame_radius(cfg, opts.frame, opts.frame_radius), compiled=not in_numpy)
    renderer = "numpy" if in_numpy else "culled" if compiled_path else "torch"
    st.extra.update(drawn_points=len(vi.points), renderer=renderer)
    df = cfg.dist_factor if opts.dist_factor is None else float(opts.dist_factor)
    batch_size = opts.batch_size
    out = np.zeros((len(kp), cfg.net.desc_dim), dtype=np.float32)
    st.keypoints = len(kp)
    st.prepare_s += time.perf_counter() - t0
    if compiled_path:
        render, embed = _compiled_stages(vi, cfg, net, trig, df, batch_size, run_net, st, in_numpy)
    else:
        render, embed = _torch_stages(vi, net, dev, df, batch_size, opts.backend, run_net)
    show = progress if progress is not None else len(kp) >= 500
    bar = None
    if show:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(kp), unit="kp", desc=f"describe {len(kp)} keypoints")

    def timed_render(a: int):
        t = time.perf_counter()
        images = render(a)
        st.render_s += time.perf_counter() - t
        return images

    def check_deadline(a: int) -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded(f"describe stopped after {a} of {len(kp)} keypoints: time limit reached")

    starts = list(range(0, len(kp), batch_size))
    # Overlap: render batch i+1 on a worker thread (the numba kernel releases the GIL) while
    # the network runs batch i. The exact path runs the stages one after the other.
    pool = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvdesc-render")
            if not opts.exact and len(starts) > 1 else None)
    try:
        pending = None
        for i, a in enumerate(starts):
            check_deadline(a)
            images = pending.result() if pending is not None else timed_render(a)
            pending = None
            if pool is not None and i + 1 < len(starts):
                pending = pool.submit(timed_render, starts[i + 1])
            t2 = time.perf_counter()
            desc = embed(images)
            out[a:a + len(desc)] = desc
            st.network_s += time.perf_counter() - t2
            if bar is not None:
                bar.update(len(desc))
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
    return out


def _compiled_stages(vi: ViewInput, cfg: ModelConfig, net, trig, df: float, batch_size: int, run_net,
                     st: DescribeStats, in_numpy: bool = False):
    """The default path's two stages, torch-free: ``render(a)`` -> (B, V, S, S) float32 depth
    images of keypoints ``a .. a + batch_size`` (numpy cameras, culled compiled renderer, or
    with ``in_numpy`` the numpy renderer: the same images) and ``embed(images)`` -> (B, D)
    float32. ``trig``: the viewpoints' trigonometry (None: ``net``'s renderer computes it, as
    its own cameras do)."""
    rc = cfg.render
    t = net.renderer.viewpoint_trig() if trig is None else trig
    eye = eye_positions(t["rho"], t["sin_phi"], t["cos_phi"], t["sin_theta"], t["cos_theta"], df)
    tan_half_fov = math.tan(math.radians(rc.fov_deg) / 2.0)
    # the world disc radii as the torch renderer scales them (float32 times the float32 ratio)
    world_r = vi.radii.astype(np.float32) * np.float32(rc.radius_ratio)
    t1 = time.perf_counter()
    index = None if in_numpy else build_index(vi.points, world_r, dtype=np.float32)
    st.index_s += time.perf_counter() - t1

    def render(a: int) -> np.ndarray:
        b = min(a + batch_size, len(vi.centres))
        up = t["up"] if vi.ups is None else vi.ups[a:b]
        mvp = camera_matrices(vi.centres[a:b], vi.normals[a:b], eye, up, t["proj_mat"]).reshape(-1, 4, 4)
        if index is None:
            images = render_points_np(vi.points, world_r, mvp, rc.image_size, rc.znear, rc.zfar, tan_half_fov)
        else:
            images = render_culled_np(index, mvp, rc.image_size, rc.znear, rc.zfar, tan_half_fov)
        return images.reshape(b - a, rc.num_views, rc.image_size, rc.image_size)

    return render, run_net.embed


def _torch_stages(vi: ViewInput, net, dev, df: float, batch_size: int, backend: str, run_net):
    """The other paths' stages (the reference path, the torch rasteriser, CUDA): the torch
    renderer module (whole cloud), then the engine."""
    import torch

    from .engines import TorchEngine, inference_model

    renderer_net = run_net.net if isinstance(run_net, TorchEngine) else inference_model(net, torch.device("cpu"))
    render_dev = dev if isinstance(run_net, TorchEngine) else torch.device("cpu")
    points, radii_t, centres, normals = (torch.from_numpy(x).to(render_dev)
                                         for x in (vi.points, vi.radii, vi.centres, vi.normals))
    ups = None if vi.ups is None else torch.from_numpy(vi.ups).to(render_dev)

    def render(a: int):
        with torch.inference_mode():
            return renderer_net.render(points, radii_t, centres[a:a + batch_size], normals[a:a + batch_size],
                                       dist_factor=df, backend=backend,
                                       ups=None if ups is None else ups[a:a + batch_size])

    def embed(images) -> np.ndarray:
        return run_net(images).cpu().numpy()

    return render, embed


def warm_up(model: MVDescModel | LoadedModel | ModelFile, options: DescribeOptions | None = None) -> float:
    """Describe a few keypoints of a small generated surface, so that what the first real call
    would pay once is paid now: the compiled rendering kernels load (or compile), the network's
    engine is built (its export read from the disk cache, :mod:`mvdesc.engines`) and compiled;
    and run the unit check every uploaded cloud gets (:func:`~mvdesc.ops.radii.scale_warning`,
    a compiled kernel of its own: about 1 s on the first request otherwise); and Open3D is
    imported (the neighbour searches then use its tree). The service runs it before it reports
    ready. Returns the seconds it took."""
    t0 = time.perf_counter()
    g = np.linspace(-0.5, 0.5, 41, dtype=np.float32)
    u, v = np.meshgrid(g, g)
    plane = np.stack([u.ravel(), v.ravel(), np.full(u.size, 1.5, np.float32)], axis=1)
    bump = np.stack([u.ravel() * 0.3, np.full(u.size, 0.2, np.float32), 1.2 + v.ravel() * 0.3], axis=1)
    cloud = np.concatenate([plane, bump])
    # more keypoints than a cold process draws in numpy: the compiled renderer is what must load
    describe(cloud, np.arange(NUMPY_KEYPOINTS + 1) * 97, model, options, progress=False)
    scale_warning(cloud)
    # a warm process finds the keypoints' neighbours with Open3D's tree, faster once it is loaded
    # (mvdesc.ops.neighbours; the same answers as the direct search a cold process uses)
    open3d()
    return time.perf_counter() - t0
