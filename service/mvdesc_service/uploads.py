"""Turning uploaded bytes and form fields into validated inputs.

Clouds go through the library's one reader (:func:`mvdesc.io.read_cloud_bytes`: the same
formats and checks as the CLI), keypoints through its one rule (:func:`mvdesc.ops.keypoints.check_keypoints`);
this module only adds what is specific to HTTP: JSON fields and the server's limits.
"""

from __future__ import annotations

import json

import numpy as np

from mvdesc import inference
from mvdesc.errors import InputError
from mvdesc.io import read_cloud_bytes
from mvdesc.ops.keypoints import check_keypoints
from mvdesc.pointcloud import PointCloud

from .errors import ApiError

UPLOAD_FORMATS = "PLY (binary or ascii), PCD, XYZ/XYZN/XYZRGB or PTS, told by the file name or the contents"
MIN_KEYPOINT_FIELD_BYTES = 1024 * 1024
BYTES_PER_INDEX = 24  # a JSON index with its separator and some whitespace


def read_cloud_upload(data: bytes, filename: str | None, field: str, max_points: int) -> PointCloud:
    """The library's one reader on an upload's bytes; messages name the form ``field``."""
    return read_cloud_bytes(data, name=field, filename=filename, max_points=max_points)


def parse_json_field(name: str, value: str | None):
    if value is None:
        return None
    try:
        return json.loads(value)
    except (ValueError, RecursionError):
        raise ApiError("invalid_json", f"{name} must be JSON (e.g. [0, 5, 17])") from None


def keypoint_field_limit(max_keypoints: int) -> int:
    """Largest keypoint field accepted, bytes: room for ``max_keypoints`` indices, at least 1 MiB."""
    return max(MIN_KEYPOINT_FIELD_BYTES, BYTES_PER_INDEX * max_keypoints)


def parse_keypoints(name: str, value: str | None, n_points: int, max_keypoints: int) -> np.ndarray | None:
    """A JSON array of distinct 0-based point indices, or None when the field is absent."""
    if value is None:
        return None
    limit = keypoint_field_limit(max_keypoints)
    if len(value) > limit:
        raise ApiError("too_many_keypoints", f"{name} is {len(value)} bytes, more than a list of this server's "
                                             f"limit of {max_keypoints} indices needs ({limit} bytes)")
    raw = parse_json_field(name, value)
    if not isinstance(raw, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in raw):
        raise ApiError("keypoints_invalid", f"{name} must be a JSON array of integer point indices")
    if len(raw) > max_keypoints:
        raise ApiError("too_many_keypoints", f"{name} has {len(raw)} indices; this server accepts at most {max_keypoints}")
    # the library's rule (empty, range, duplicates); Python ints beyond int64 are range errors there
    return check_keypoints(raw, n_points, what=name)


def parse_origin(value: str | None) -> tuple[float, float, float]:
    """The form field ``sensor_origin`` (JSON ``[x, y, z]`` or ``x,y,z``, metres; absent: the origin)."""
    return _library_rule(inference.parse_origin, value, "sensor_origin")


def parse_radius(value: str | None) -> float | str | None:
    """The form field ``radius`` (metres or ``per-point``; absent: the model's)."""
    return _library_rule(inference.parse_radius, value, "radius")


def _library_rule(parse, value, name):
    try:
        return parse(value, name)
    except InputError as exc:
        raise ApiError(exc.code, exc.message) from None
