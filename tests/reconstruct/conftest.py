"""A tiny simulated scene (what `mvdesc synth --scenes 1 --fragments-per-scene 4
--frames-per-fragment 10 --image-scale 0.25 --voxel-size 0.02` writes) and one reconstruction of
it at 200 keypoints per fragment, shared by the reconstruction tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

KEYPOINTS = 200


@pytest.fixture(scope="session")
def scene(tmp_path_factory) -> Path:
    from mvdesc.fusion import FusionParams
    from mvdesc.synth import DepthCamera, SynthConfig, generate

    out = tmp_path_factory.mktemp("reconstruct-scene")
    generate(out, SynthConfig(scenes=1, seed=0, fragments_per_scene=4, frames_per_fragment=10),
             DepthCamera().scaled(0.25), FusionParams.for_voxel(0.02))
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


@pytest.fixture(scope="session")
def truth(scene) -> dict[int, np.ndarray]:
    """Each fragment's true pose in fragment 0's frame, from the `.info.txt` base poses."""
    from mvdesc.threedmatch import read_info

    base = {k: read_info(scene / f"cloud_bin_{k}.info.txt")["base_pose"] for k in range(4)}
    return {k: np.linalg.inv(base[0]) @ base[k] for k in base}


@pytest.fixture(scope="session")
def baseline(scene, tmp_path_factory):
    """One uninterrupted in-process run (workers 1) and its output folder; its descriptor cache
    is shared by the other runs through `cache_dir`."""
    from mvdesc.reconstruct import ReconstructOptions, reconstruct

    out = tmp_path_factory.mktemp("reconstruct-baseline") / "out"
    cache = out.parent / "cache"
    result = reconstruct(scene, out, ReconstructOptions(num_keypoints=KEYPOINTS), workers=1, cache_dir=cache)
    return result, out, cache
