"""Hand-written cloud files (PLY, PCD, XYZ, PTS) for tests, and a corpus of broken ones that every
entry point (CLI, library, service) must refuse with the same code.

The library's tests (tests/io) run the whole corpus; the layers above it (CLI, service app, live
service) run :data:`REPRESENTATIVE_MALFORMED`, which covers every error code once, since they share
the library's reader and only need to show each kind of refusal is passed through intact."""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np


def header(n, fmt="binary_little_endian", props=("x", "y", "z"), ptype="float", extra=""):
    lines = ["ply", f"format {fmt} 1.0", f"element vertex {n}"]
    lines += [f"property {ptype} {p}" for p in props]
    return ("\n".join(lines) + "\n" + extra + "end_header\n").encode()


def binary_ply(points: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    props = ("x", "y", "z") + (("nx", "ny", "nz") if normals is not None else ())
    cols = [points] + ([normals] if normals is not None else [])
    return header(len(points), props=props) + np.hstack(cols).astype("<f4").tobytes()


def ascii_ply(points: np.ndarray) -> bytes:
    body = "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in points)
    return header(len(points), fmt="ascii") + body.encode()


def pcd_header(n, data="binary", fields=("x", "y", "z"), size=4, ftype="F", points=None, width=None) -> bytes:
    k = len(fields)
    lines = ["# .PCD v0.7", "VERSION 0.7", "FIELDS " + " ".join(fields), "SIZE " + " ".join([str(size)] * k),
             "TYPE " + " ".join([ftype] * k), "COUNT " + " ".join(["1"] * k), f"WIDTH {n if width is None else width}",
             "HEIGHT 1", "VIEWPOINT 0 0 0 1 0 0 0", f"POINTS {n if points is None else points}", f"DATA {data}"]
    return ("\n".join(lines) + "\n").encode()


def binary_pcd(points: np.ndarray) -> bytes:
    return pcd_header(len(points)) + points.astype("<f4").tobytes()


def text_rows(points: np.ndarray) -> bytes:
    return "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in points).encode()


def pts_file(points: np.ndarray, count: int | None = None) -> bytes:
    return f"{len(points) if count is None else count}\n".encode() + text_rows(points)


class Malformed(NamedTuple):
    """A broken cloud file: what the service answers (``status``, ``code``; the upload is named
    ``filename``), the code the library and CLI give for the same file (``lib_code``: differs
    only where the service's point limit is hit first), and a phrase the message must contain."""

    filename: str
    data: bytes
    status: int
    code: str
    says: str
    lib_code: str | None = None

    @property
    def library_code(self) -> str:
        return self.lib_code or self.code


def malformed_corpus(points: np.ndarray) -> dict[str, Malformed]:
    """name -> :class:`Malformed`: truncated files, lying headers, NaN/inf, empty files, wrong
    property types, huge declared counts and binary garbage, in every readable format."""
    pts = points[:100].astype(np.float32)
    good = binary_ply(pts)
    nan = pts.copy()
    nan[7, 1] = np.nan
    inf = pts.copy()
    inf[3, 0] = np.inf
    body = pts.astype("<f4").tobytes()
    ascii_body = ascii_ply(pts).split(b"end_header\n")[1]
    garbage = bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8))
    M = Malformed
    return {
        # PLY
        "truncated_binary": M("c.ply", good[:-200], 400, "ply_malformed", "truncated"),
        "truncated_mid_header": M("c.ply", good[:40], 400, "ply_malformed", "end_header"),
        "header_declares_more_binary": M("c.ply", header(150) + body, 400, "ply_malformed", "declares 150 vertices"),
        "header_declares_fewer_binary": M("c.ply", header(90) + body, 400, "ply_malformed", "declares"),
        "big_endian_truncated": M("c.ply", header(100, fmt="binary_big_endian") + pts.astype(">f4").tobytes()[:-12], 400,
                                  "ply_malformed", "truncated"),
        "header_declares_more_ascii": M("c.ply", header(105, fmt="ascii") + ascii_body, 400, "ply_malformed", "declares 105"),
        "header_declares_fewer_ascii": M("c.ply", header(95, fmt="ascii") + ascii_body, 400, "ply_malformed", "declares 95"),
        "ascii_non_numeric": M("c.ply", header(2, fmt="ascii") + b"0 0 0\n1 abc 1\n", 400, "ply_malformed", "not a row of numbers"),
        "ascii_wrong_width": M("c.ply", header(2, fmt="ascii") + b"0 0 0\n1 1\n", 400, "ply_malformed", "has 2 values"),
        "nan_binary": M("c.ply", binary_ply(nan), 422, "cloud_nonfinite", "NaN or infinite"),
        "inf_binary": M("c.ply", binary_ply(inf), 422, "cloud_nonfinite", "NaN or infinite"),
        "nan_ascii": M("c.ply", header(2, fmt="ascii") + b"0 0 0\nnan 1 1\n", 422, "cloud_nonfinite", "index 1"),
        "inf_overflow_ascii": M("c.ply", header(2, fmt="ascii") + b"0 0 0\n1e400 1 1\n", 422, "cloud_nonfinite", "index 1"),
        "empty_file": M("c.ply", b"", 422, "cloud_empty", "empty"),
        "zero_vertices": M("c.ply", header(0), 422, "cloud_empty", "no points"),
        "huge_vertex_count": M("c.ply", header(10**12) + body, 413, "too_many_points", "10000000000",
                               lib_code="ply_malformed"),
        "string_property": M("c.ply", header(3, ptype="string"), 400, "ply_malformed", "property"),
        "duplicate_property": M("c.ply", header(1, props=("x", "y", "z", "x")) + np.zeros(4, "<f4").tobytes(), 400,
                                "ply_malformed", "twice"),
        "list_x": M("c.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty list uchar float x\n"
                    b"property float y\nproperty float z\nend_header\n", 422, "ply_unsupported_properties", "list"),
        "missing_z": M("c.ply", header(2, props=("x", "y")) + np.zeros(4, "<f4").tobytes(), 422,
                       "ply_unsupported_properties", "'z' is missing"),
        "partial_normals": M("c.ply", header(1, props=("x", "y", "z", "nx")) + np.zeros(4, "<f4").tobytes(), 422,
                             "ply_unsupported_properties", "nx, ny, nz"),
        "no_end_header": M("c.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", 400, "ply_malformed",
                           "end_header"),
        "bad_format": M("c.ply", b"ply\nformat binary_middle_endian 1.0\nelement vertex 1\nend_header\n", 400,
                        "ply_malformed", "format"),
        "non_ascii_header": M("c.ply", "ply\nformat ascii 1.0\ncomment \u00e9\u00e8\nelement vertex 1\nproperty float x\n"
                              "property float y\nproperty float z\nend_header\n0 0 0\n".encode("utf-8"), 400,
                              "ply_malformed", "not ASCII"),
        "negative_count": M("c.ply", b"ply\nformat ascii 1.0\nelement vertex -5\nproperty float x\nend_header\n", 400,
                            "ply_malformed", "element line"),
        "not_a_ply_obj": M("c.ply", b"v 0 0 0\nv 1 1 1\n", 415, "cloud_not_ply", "not a PLY"),
        "random_bytes": M("c.ply", garbage, 415, "cloud_not_ply", "not a PLY"),
        "ply_magic_then_garbage": M("c.ply", b"ply\n" + garbage, 400, "ply_malformed", "end_header"),
        "face_element_first": M("c.ply", b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\n"
                                b"element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
                                b"0 0 0\n", 422, "ply_unsupported_properties", "first element"),
        # PCD
        "pcd_truncated_binary": M("c.pcd", binary_pcd(pts)[:-50], 400, "pcd_malformed", "truncated"),
        "pcd_points_lie": M("c.pcd", pcd_header(100, points=120) + body, 400, "pcd_malformed", "POINTS 120"),
        "pcd_declares_more": M("c.pcd", pcd_header(130) + body, 400, "pcd_malformed", "declares 130 points"),
        "pcd_ascii_non_numeric": M("c.pcd", pcd_header(2, "ascii") + b"0 0 0\n1 x 1\n", 400, "pcd_malformed", "not a row"),
        "pcd_ascii_short_row": M("c.pcd", pcd_header(2, "ascii") + b"0 0 0\n1 1\n", 400, "pcd_malformed", "has 2 values"),
        "pcd_ascii_extra_rows": M("c.pcd", pcd_header(2, "ascii") + b"0 0 0\n1 1 1\n2 2 2\n", 400, "pcd_malformed", "3 lines"),
        "pcd_missing_z": M("c.pcd", pcd_header(2, fields=("x", "y")) + np.zeros(4, "<f4").tobytes(), 400, "pcd_malformed",
                           "'z' is missing"),
        "pcd_bad_type": M("c.pcd", pcd_header(2, ftype="Q") + np.zeros(6, "<f4").tobytes(), 400, "pcd_malformed", "type"),
        "pcd_compressed_truncated": M("c.pcd", pcd_header(100, "binary_compressed") + struct.pack("<II", 900, 1200)
                                      + b"\0" * 100, 400, "pcd_malformed", "truncated"),
        "pcd_nan": M("c.pcd", binary_pcd(nan), 422, "cloud_nonfinite", "NaN or infinite"),
        "pcd_huge_count": M("c.pcd", pcd_header(10**12) + body, 413, "too_many_points", "10000000000",
                            lib_code="pcd_malformed"),
        "pcd_zero_points": M("c.pcd", pcd_header(0), 422, "cloud_empty", "no points"),
        "pcd_garbage": M("c.pcd", garbage, 400, "pcd_malformed", "not a PCD"),
        # XYZ / PTS text
        "xyz_non_numeric": M("c.xyz", b"0 0 0\n1 2 3\n4 abc 6\n", 400, "xyz_malformed", "line 3"),
        "xyz_short_row": M("c.xyz", b"0 0 0\n1 2\n", 400, "xyz_malformed", "line 2 has 2 values"),
        "xyz_commas": M("c.xyz", b"0,0,0\n1,1,1\n", 400, "xyz_malformed", "has 1 values"),
        "xyz_nan": M("c.xyz", b"0 0 0\nnan 1 1\n", 422, "cloud_nonfinite", "NaN or infinite"),
        "xyz_only_comments": M("c.xyz", b"# nothing here\n\n", 422, "cloud_empty", "no points"),
        "xyzn_missing_normals": M("c.xyzn", b"0 0 0 0 0 1\n1 1 1\n", 400, "xyz_malformed", "expected 6"),
        "xyz_binary_garbage": M("c.xyz", garbage, 400, "xyz_malformed", "binary"),
        "pts_count_lies": M("c.pts", pts_file(pts[:3], count=5), 400, "pts_malformed", "declares 5 points"),
        "pts_blank_line": M("c.pts", b"3\n0 0 0\n\n1 1 1\n2 2 2\n", 400, "pts_malformed", "blank"),
        "pts_no_count": M("c.pts", text_rows(pts[:3]), 400, "pts_malformed", "point count"),
        # no usable name, contents not a cloud
        "unknown_binary": M("upload.bin", garbage, 415, "cloud_bad_format", "format"),
    }


#: A few names of :func:`malformed_corpus`, one per error code it yields (so one per format family, a
#: truncated file, headers that lie, and the cases where the service's point limit answers first):
#: what the layers above the library parametrise over. tests/io checks it still covers every code.
REPRESENTATIVE_MALFORMED: tuple[str, ...] = (
    "truncated_binary",  # ply_malformed: a truncated file
    "header_declares_more_binary",  # ply_malformed: a header that lies
    "list_x",  # ply_unsupported_properties
    "nan_binary",  # cloud_nonfinite
    "empty_file",  # cloud_empty
    "huge_vertex_count",  # too_many_points at the service, ply_malformed in the library
    "random_bytes",  # cloud_not_ply
    "pcd_points_lie",  # pcd_malformed: a header that lies
    "pcd_huge_count",  # too_many_points at the service, pcd_malformed in the library
    "xyz_non_numeric",  # xyz_malformed
    "pts_count_lies",  # pts_malformed
    "unknown_binary",  # cloud_bad_format
)


def representative_corpus(points: np.ndarray) -> dict[str, Malformed]:
    """The :data:`REPRESENTATIVE_MALFORMED` entries of :func:`malformed_corpus`, in that order."""
    corpus = malformed_corpus(points)
    return {name: corpus[name] for name in REPRESENTATIVE_MALFORMED}
