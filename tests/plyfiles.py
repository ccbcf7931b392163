"""Hand-written PLY bytes for service tests, including broken ones."""

from __future__ import annotations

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


def malformed_corpus(points: np.ndarray) -> dict[str, tuple[bytes, int, str]]:
    """name -> (file bytes, expected status, expected error code)."""
    pts = points[:100].astype(np.float32)
    good = binary_ply(pts)
    nan = pts.copy()
    nan[7, 1] = np.nan
    inf = pts.copy()
    inf[3, 0] = np.inf
    body = pts.astype("<f4").tobytes()
    return {
        "truncated_binary": (good[:-200], 400, "ply_malformed"),
        "header_declares_fewer_binary": (header(90) + body, 400, "ply_malformed"),
        "header_declares_more_ascii": (header(105, fmt="ascii") + ascii_ply(pts).split(b"end_header\n")[1], 400,
                                       "ply_malformed"),
        "header_declares_fewer_ascii": (header(95, fmt="ascii") + ascii_ply(pts).split(b"end_header\n")[1], 400,
                                        "ply_malformed"),
        "ascii_non_numeric": (header(2, fmt="ascii") + b"0 0 0\n1 abc 1\n", 400, "ply_malformed"),
        "ascii_wrong_width": (header(2, fmt="ascii") + b"0 0 0\n1 1\n", 400, "ply_malformed"),
        "nan_binary": (binary_ply(nan), 422, "cloud_nonfinite"),
        "inf_binary": (binary_ply(inf), 422, "cloud_nonfinite"),
        "nan_ascii": (header(2, fmt="ascii") + b"0 0 0\nnan 1 1\n", 422, "cloud_nonfinite"),
        "empty_file": (b"", 422, "cloud_empty"),
        "zero_vertices": (header(0), 422, "cloud_empty"),
        "huge_vertex_count": (header(10**12) + body, 413, "too_many_points"),
        "string_property": (header(3, ptype="string"), 400, "ply_malformed"),
        "list_x": (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty list uchar float x\n"
                   b"property float y\nproperty float z\nend_header\n", 422, "ply_unsupported_properties"),
        "missing_z": (header(2, props=("x", "y")) + np.zeros(4, "<f4").tobytes(), 422, "ply_unsupported_properties"),
        "no_end_header": (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", 400, "ply_malformed"),
        "bad_format": (b"ply\nformat binary_middle_endian 1.0\nelement vertex 1\nend_header\n", 400, "ply_malformed"),
        "non_ascii_header": ("ply\nformat ascii 1.0\ncomment \u00e9\u00e8\nelement vertex 1\nproperty float x\n"
                             "property float y\nproperty float z\nend_header\n0 0 0\n".encode("utf-8"), 400,
                             "ply_malformed"),
        "negative_count": (b"ply\nformat ascii 1.0\nelement vertex -5\nproperty float x\nend_header\n", 400,
                           "ply_malformed"),
        "not_a_ply_obj": (b"v 0 0 0\nv 1 1 1\n", 415, "cloud_not_ply"),
        "random_bytes": (bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)), 415, "cloud_not_ply"),
        "face_element_first": (b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\n"
                               b"element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
                               b"0 0 0\n", 422, "ply_unsupported_properties"),
    }
