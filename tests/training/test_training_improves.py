"""A short, CI-sized training run on tiny simulated rooms learns: its held-out inlier ratio
rises above the initial model's by a margin (the same validation pairs and keypoints, through
the one inference path), with canonical sampling and the augmentations on."""

from __future__ import annotations

import pytest

from mvdesc.fusion import FusionParams
from mvdesc.synth import DepthCamera, SynthConfig, generate
from mvdesc.training import loop as L
from mvdesc.training.config import load_config
from mvdesc.training.pairs import FragmentStore, load_training_data
from mvdesc.training.validate import choose_val_pairs, validate


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    out = tmp_path_factory.mktemp("rooms")
    cfg = SynthConfig(scenes=3, seed=77, fragments_per_scene=4, frames_per_fragment=10, min_overlap=0.2,
                      kinds=("office", "kitchen", "living_room"))
    generate(out, cfg, DepthCamera().scaled(0.25), FusionParams(voxel_size=0.02, truncation=0.06, grid=(150, 150, 150)))
    return out


def test_a_short_run_beats_its_initial_model_on_held_out_rooms(rooms, tmp_path):
    cfg = load_config(None, [
        "model.render.image_size=16", "model.voxel_size=0.025", 'loss="info_nce"', "point_pairs=32",
        "min_separation=0.05", "min_overlap=0.2", "max_steps=200", "steps_per_epoch=200", "renderer_every=20",
        'val_scenes=["synth-s77-0002"]', "val_pairs=6", "val_keypoints=250", "val_every=200", "progress=false",
        "tensorboard=false", "plots=false", "threads=2", "aug_gravity=0.3", "seed=1",
    ])
    data = load_training_data(rooms, cfg, tmp_path / "cache")
    assert data.val_scenes == ["synth-s77-0002"] and "synth-s77-0002" not in {p.scene for p in data.train}
    model, _, _ = L.build_model(cfg, None)  # the run's own initial model (seeded)
    store = FragmentStore(tmp_path / "cache", cfg.knn, whole_normals=False)
    # every pair of the held-out room, 250 keypoints each: with 4 pairs of 120 keypoints (2 to 5
    # correct matches a pair) the measured gain moved across the margin between CPU generations
    val_pairs = choose_val_pairs(data.val, cfg.val_pairs, cfg.seed)
    assert val_pairs and {p.scene for p in val_pairs} == {"synth-s77-0002"}  # held-out rooms only
    before = validate(model, data, store, val_pairs, cfg, "cpu")
    summary = L.train(rooms, tmp_path / "run", cfg)
    after = summary["validation"]
    assert summary["step"] == 200
    print("held-out before / after:", before, after)
    assert after["val_inlier_ratio"] >= before["val_inlier_ratio"] + 0.05, (before, after)
    assert after["val_inlier_ratio"] >= 1.5 * before["val_inlier_ratio"], (before, after)
