"""Form fields shared by the upload endpoints, and the request-schema rules the server enforces.

``describe_options`` is the one dependency for the fields that say how a cloud is drawn
(``radius``, ``dist_factor``, ``sensor_origin``, ``frame``): both ``/v1/describe`` and
``/v1/register`` take them and turn them into the library's :class:`~mvdesc.inference.DescribeOptions`
(parsed by the library's one parser, through :mod:`mvdesc_service.uploads`).

The ``*_SCHEMA`` constants and :func:`limit_rules` state in the OpenAPI request schema what the
server checks by hand (so they only document; the checks stay the library's, with its error codes).
"""

from __future__ import annotations

from typing import Any

from fastapi import Depends, Form

from mvdesc.config import FRAMES
from mvdesc.inference import DescribeOptions

from .deps import ServiceState, get_state
from .errors import ApiError
from .settings import Settings
from .uploads import parse_origin, parse_radius

# A number as a form field writes it (bounded digits: always finite), metres.
_NUMBER = r"-?(0|[1-9][0-9]{0,5})(\.[0-9]{1,6})?([eE][-+]?[0-9]{1,2})?"
_INDEX = r"(0|[1-9][0-9]{0,8})"

RADIUS_SCHEMA: dict[str, Any] = {
    "anyOf": [{"type": "number", "exclusiveMinimum": 0}, {"type": "string", "const": "per-point"}],
}
ORIGIN_SCHEMA: dict[str, Any] = {
    "type": "string",
    "pattern": rf"^ *(\[ *{_NUMBER} *, *{_NUMBER} *, *{_NUMBER} *\]|{_NUMBER} *, *{_NUMBER} *, *{_NUMBER}) *$",
}
FRAME_SCHEMA: dict[str, Any] = {"type": "string", "enum": list(FRAMES)}

FRAME_HELP = ("keypoint frame (default: the one the model was trained in): 'up' (the checkpoint's up vector: upright scans) "
              "or 'local' (each keypoint's own tangent axis: the same descriptor however the cloud is turned)")
ORIGIN_HELP = ("where the sensor was, in the cloud's own frame, metres: JSON [x, y, z] or x,y,z (default the origin); "
               "normals face it, and registration's free-space check looks from it")

# Fields holding a JSON array of point indices, and the sampled count, in any upload body.
KEYPOINT_FIELDS = ("keypoints", "source_keypoints", "target_keypoints")


def keypoints_pattern(max_keypoints: int) -> str:
    """A JSON array of 1 to ``max_keypoints`` non-negative integer indices (spaces allowed)."""
    return rf"^\[ *{_INDEX}( *, *{_INDEX}){{0,{max_keypoints - 1}}} *\]$"


def limit_rules(settings: Settings) -> dict[str, dict[str, Any]]:
    """Property name -> schema keywords that this server's limits add to every upload body."""
    rules: dict[str, dict[str, Any]] = {k: {"pattern": keypoints_pattern(settings.max_keypoints)} for k in KEYPOINT_FIELDS}
    rules["num_keypoints"] = {"maximum": settings.max_keypoints}
    return rules


async def describe_options(
    radius: str | None = Form(None, description="point radius in metres, or 'per-point' (default: the model's)",
                              json_schema_extra=RADIUS_SCHEMA),
    dist_factor: float | None = Form(None, gt=0, description="viewpoint distance multiplier (3 for outdoor scans)"),
    sensor_origin: str | None = Form(None, description=ORIGIN_HELP, json_schema_extra=ORIGIN_SCHEMA),
    frame: str | None = Form(None, description=FRAME_HELP, json_schema_extra=FRAME_SCHEMA),
    state: ServiceState = Depends(get_state),
) -> DescribeOptions:
    """The upload's drawing options with the server's device, precision and engine; checked here,
    before the upload is read (``bad_parameter``: 422)."""
    s = state.settings
    return DescribeOptions(radius=parse_radius(radius), dist_factor=dist_factor, sensor_origin=parse_origin(sensor_origin),
                           device=s.device, precision=s.precision, engine=s.engine, frame=frame)


def check_num_keypoints(num_keypoints: int | None, settings: Settings) -> None:
    """``too_many_keypoints`` (413) for a sampled count over the server's limit."""
    if num_keypoints is not None and num_keypoints > settings.max_keypoints:
        raise ApiError("too_many_keypoints", f"num_keypoints={num_keypoints}; this server accepts at most {settings.max_keypoints}")
