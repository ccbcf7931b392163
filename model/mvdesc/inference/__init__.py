"""The one inference path: ``describe(cloud, keypoints, model) -> (K, D) float32``.

Used by the CLI, the evaluation, the service and the tests.

Its default path on the CPU needs no torch: the cameras are built in numpy
(:mod:`mvdesc.render.numpy_cameras`, torch's bits), the compiled culled renderer draws them
(:func:`~mvdesc.render.culling.render_culled_np`) and the network runs on OpenVINO. Given a
:class:`~mvdesc.model_file.ModelFile` (a checkpoint read without torch: what ``mvdesc describe``
loads) that path imports torch only when it must: another engine, device or backend, the
reference path, or a network not exported yet (the export, and the viewpoints' trigonometry
that torch computes, are kept in the disk cache by the first run, :mod:`mvdesc.engines`).

Modules: :mod:`~mvdesc.inference.options` (what is asked, what is reported),
:mod:`~mvdesc.inference.views` (the renderer's input, shared with training),
:mod:`~mvdesc.inference.stages` (render and network stages of each path),
:mod:`~mvdesc.inference.cached` (a cloud kept for many calls, prepared once) and
:mod:`~mvdesc.inference.describing` (the describe loop, several clouds in one loop, and the warm-up).
"""

from __future__ import annotations

from ..engines import ENGINES, PRECISIONS
from .cached import CachedCloud
from .describing import NUMPY_KEYPOINTS, describe, describe_clouds, warm_up
from .options import DEFAULT_BATCH, DeadlineExceeded, DescribeOptions, DescribeStats, parse_origin, parse_radius
from .views import ViewInput, frame_radius, view_input

__all__ = ["CachedCloud", "DescribeOptions", "DescribeStats", "DeadlineExceeded", "ViewInput", "describe", "describe_clouds", "view_input", "warm_up",
           "ENGINES", "PRECISIONS", "DEFAULT_BATCH", "NUMPY_KEYPOINTS", "frame_radius", "parse_origin", "parse_radius"]
