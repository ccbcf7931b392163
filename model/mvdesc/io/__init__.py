"""Files in and out: point clouds (one reader module per format, one dispatcher), keypoint
files, the raw RGB-D layout, and the one atomic writer.

``read_cloud`` / ``read_cloud_bytes`` / ``sniff_format`` / ``as_cloud``: :mod:`.clouds`;
formats: :mod:`.ply`, :mod:`.pcd`, :mod:`.text` (xyz, xyzn, xyzrgb, pts); ``read_keypoints``:
:mod:`.keypoints`; raw RGB-D scenes: :mod:`.rgbd`; writing through a temporary file: :mod:`.atomic`.
"""

from .clouds import as_cloud, read_cloud, read_cloud_bytes, sniff_format
from .common import READABLE_SUFFIXES
from .keypoints import read_keypoints

__all__ = ["READABLE_SUFFIXES", "as_cloud", "read_cloud", "read_cloud_bytes", "read_keypoints", "sniff_format"]
