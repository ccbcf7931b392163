"""Clouds in, results out: the library calls the CLI and the service share.

* :func:`describe_cloud` -- read/validate one cloud, fix its keypoints (given or sampled),
  describe them.
* :func:`register_clouds` -- the same for two clouds, then :func:`~mvdesc.registration.register`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .inference import CachedCloud, DescribeOptions, DescribeStats, describe, describe_clouds
from .inference.cached import cloud_of
from .io import as_cloud
from .model_file import ModelFile
from .ops.keypoints import check_keypoints, sample_keypoints, sample_warning
from .pointcloud import CloudLike, PointCloud
from .registration import IcpOptions, RansacOptions, Registration, SuccessRule, register

if TYPE_CHECKING:
    from .checkpoint import LoadedModel
    from .network import MVDescModel

DEFAULT_NUM_KEYPOINTS = 1000
DEFAULT_VOXEL = 0.025  # metres: the canonical sample of models drawing the cloud as given (ICP, overlap)


@dataclass
class PreparedCloud:
    """A validated cloud, its (K,) int64 keypoints, and the warnings met on the way (the
    file's, and a short cloud for the requested keypoint count), each prefixed with the cloud's name."""

    cloud: PointCloud
    keypoints: np.ndarray
    warnings: list[str] = field(default_factory=list)


def prepare(
    cloud: CloudLike, keypoints=None, num_keypoints: int | None = None, seed: int = 0, what: str = "cloud",
    default_keypoints: int = DEFAULT_NUM_KEYPOINTS,
) -> PreparedCloud:
    """Read/validate a cloud and fix its keypoints: given (checked by
    :func:`~mvdesc.ops.keypoints.check_keypoints`), or ``num_keypoints`` sampled with ``seed``
    (``default_keypoints`` when None, silently capped at the cloud's size; an explicit count
    larger than the cloud is capped with a warning). Normals are left to :func:`describe`."""
    pc = as_cloud(cloud)
    warnings = list(pc.warnings)
    if keypoints is not None:
        kp = check_keypoints(keypoints, len(pc), what=f"{what}_keypoints" if what != "cloud" else "keypoints")
    else:
        kp = sample_keypoints(len(pc), num_keypoints or default_keypoints, seed)
        w = sample_warning(len(pc), num_keypoints, what) if num_keypoints else None
        if w:
            warnings.append(w)
    return PreparedCloud(pc, kp, warnings)


def describe_cloud(
    cloud: CloudLike | CachedCloud, model: MVDescModel | LoadedModel | ModelFile, options: DescribeOptions | None = None, *,
    keypoints=None, num_keypoints: int | None = None, seed: int = 0, progress: bool | None = None,
    stats: DescribeStats | None = None, deadline: float | None = None,
) -> tuple[np.ndarray, PreparedCloud]:
    """Descriptors (K, D) float32 of one cloud's keypoints (given, else ``num_keypoints``
    sampled with ``seed``; :func:`prepare`) and the prepared cloud (keypoints, warnings). A
    :class:`~mvdesc.inference.CachedCloud` is described as such (its drawn cloud kept)."""
    prep = prepare(cloud_of(cloud), keypoints, num_keypoints, seed=seed)
    drawn = cloud if isinstance(cloud, CachedCloud) else prep.cloud
    desc = describe(drawn, prep.keypoints, model, options, progress=progress, stats=stats, deadline=deadline)
    return desc, prep


def register_clouds(
    source: CloudLike | CachedCloud,
    target: CloudLike | CachedCloud,
    model: MVDescModel | LoadedModel | ModelFile,
    options: DescribeOptions | None = None,
    *,
    source_keypoints=None,
    target_keypoints=None,
    num_keypoints: int | None = None,
    ransac: RansacOptions | None = None,
    icp: IcpOptions | bool = True,
    rule: SuccessRule | None = SuccessRule(),
    progress: bool | None = None,
    stats: DescribeStats | None = None,
    deadline: float | None = None,
    default_keypoints: int = DEFAULT_NUM_KEYPOINTS,
) -> tuple[Registration, PreparedCloud, PreparedCloud]:
    """Register ``source`` onto ``target``; the result maps source into target's frame.

    Keypoints not given are sampled (``num_keypoints``, default ``default_keypoints`` = 1000 or
    all points if fewer), seeded by the RANSAC seed (source) and the seed + 1 (target). Both
    clouds are described with ``options`` (:class:`~mvdesc.inference.DescribeOptions`), in one
    pipeline (:func:`~mvdesc.inference.describe_clouds`).
    RANSAC's transform is refined by ICP on the clouds' canonical samples (``icp`` True: at
    the model's voxel, :func:`canonical_voxel`, and the RANSAC distance; an
    :class:`~mvdesc.registration.IcpOptions`; False: RANSAC only) and kept only when it does
    not make the fit worse; ``rule`` decides whether the result counts as found.
    Returns the registration and both prepared clouds (their ``warnings`` say "source: ..." /
    "target: ..."). Each cloud's canonical sample is made once: describing draws it, and the
    registration's cloud tests and ICP use the same (a :class:`~mvdesc.inference.CachedCloud`
    keeps it for later calls).
    """
    opts = ransac or RansacOptions()
    voxel = canonical_voxel(model, options)
    if icp is True:
        icp = IcpOptions(distance=opts.distance, voxel=voxel)
    # kept clouds: what describing draws of each is there afterwards for the registration
    kept = [c if isinstance(c, CachedCloud) else CachedCloud(c) for c in (source, target)]
    src = prepare(kept[0].cloud, source_keypoints, num_keypoints, seed=opts.seed, what="source",
                  default_keypoints=default_keypoints)
    tgt = prepare(kept[1].cloud, target_keypoints, num_keypoints, seed=opts.seed + 1, what="target",
                  default_keypoints=default_keypoints)
    run = dict(progress=progress, stats=stats, deadline=deadline)
    # one pipeline: the target's renderer input is prepared while the network runs the source
    d_src, d_tgt = describe_clouds([(kept[0], src.keypoints), (kept[1], tgt.keypoints)], model, options, **run)
    result = register(
        src.cloud.points[src.keypoints], tgt.cloud.points[tgt.keypoints], d_src, d_tgt, opts, icp or None,
        source_cloud=src.cloud.points, target_cloud=tgt.cloud.points, target_normals=tgt.cloud.normals, rule=rule,
        voxel=voxel, sensor_origin=options.sensor_origin if options is not None else (0.0, 0.0, 0.0),
        samples=(kept[0].sample(voxel), kept[1].sample(voxel)),
    )
    return result, src, tgt


def canonical_voxel(model: MVDescModel | LoadedModel | ModelFile, options: DescribeOptions | None = None) -> float:
    """The voxel (metres) of the clouds' canonical samples in registration: the one the model
    draws (``options.voxel_size`` when set, else the checkpoint's), or :data:`DEFAULT_VOXEL`
    for a model that draws the cloud as given."""
    cfg = model.cfg if isinstance(model, ModelFile) else getattr(model, "model", model).cfg
    v = (options or DescribeOptions()).resolved_voxel_size(cfg)
    return v if v > 0 else DEFAULT_VOXEL
