"""Whole runs: resume (after a stop, across an epoch boundary, a decay and validation, after
SIGTERM) reproduces the uninterrupted run bit for bit, two processes keep identical replicas,
the CLI writes checkpoints and curves and fine-tunes, low-overlap weighting and validation."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from trainingdata import ROOT, raises_code, tiny, tiny_overrides, write_training_scenes
from typer.testing import CliRunner

from mvdesc.checkpoint import load_checkpoint, save_checkpoint
from mvdesc.cli import app
from mvdesc.errors import InputError
from mvdesc.network import MVDescModel
from mvdesc.training import load_config, train
from mvdesc.training.loop import low_val_pairs, run_config
from mvdesc.training.pairs import load_training_data
from mvdesc.training.schedule import epoch_order, pair_index, train_weights
from mvdesc.training.validate import choose_val_pairs


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    return write_training_scenes(tmp_path_factory.mktemp("train-data"))


def _final_state(run: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return {k: v for k, v in load_file(str(run / "state.safetensors")).items() if not k.startswith("rng.")}


def _assert_same_final_state(run_a: Path, run_b: Path) -> None:
    """The two runs' saved training states (weights, optimisers, step, pair order) are bit-identical."""
    a, b = _final_state(run_a), _final_state(run_b)
    assert sorted(a) == sorted(b)
    diff = [k for k in a if not torch.equal(a[k], b[k])]
    assert not diff, diff


def _sigterm_after_first_step(cmd: list[str], env: dict, run: Path) -> tuple[int, str]:
    """Start the training command ``cmd`` (writing to ``run``), send SIGTERM once its first step is
    logged, wait for it; returns (exit code, stderr)."""
    import signal
    import time

    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not ((run / "metrics.jsonl").is_file() and (run / "metrics.jsonl").read_text().strip()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() is not None else "timeout"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


def test_resume_reproduces_the_uninterrupted_run_bit_for_bit(data_root, tmp_path):
    cfg = tiny(max_steps=3, renderer_every=3, val_pairs=0)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 3 and not whole["interrupted"]
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 2)
    assert part["interrupted"] and part["step"] == 2
    with raises_code("run_exists"):
        train(data_root, tmp_path / "part", cfg)
    rest = train(data_root, tmp_path / "part", cfg, resume=True)  # step 3 is a renderer step
    assert rest["step"] == 3
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    rows = [json.loads(x) for x in (tmp_path / "part" / "metrics.jsonl").read_text().splitlines()]
    ref = [json.loads(x) for x in (tmp_path / "whole" / "metrics.jsonl").read_text().splitlines()]
    assert [r["loss"] for r in rows] == [r["loss"] for r in ref]
    ckpt = load_checkpoint(tmp_path / "part" / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == 3 and ckpt.meta["config"]["renderer_every"] == 3 and ckpt.meta["hardware"]["cpus"]


def _comparable_rows(run: Path) -> list[dict]:
    """metrics.jsonl without its timings (wall clock differs between runs, nothing else may)."""
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not (k.endswith("_s") or k.endswith("per_s"))} for r in rows]


def test_resume_across_an_epoch_boundary_a_decay_and_validation_is_bit_for_bit(data_root, tmp_path):
    # 2-step epochs, the learning rate x0.1 after the first, validation every 2 steps, augmentations on:
    # stopped at step 3 (after the boundary, the decay and a validation), resumed to step 6
    cfg = tiny(steps_per_epoch=2, epochs=3, lr_decay_epochs=1, renderer_every=2, val_pairs=1, val_every=2,
               aug_so3=0.5, aug_voxel=0.5, aug_keep=0.5, aug_noise_max=0.002)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 6 and not whole["interrupted"]
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 3)
    assert part["interrupted"] and part["step"] == 3
    rest = train(data_root, tmp_path / "part", cfg, resume=True)
    assert rest["step"] == 6
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    ref, rows = _comparable_rows(tmp_path / "whole"), _comparable_rows(tmp_path / "part")
    assert rows == ref
    lrs = [r["lr"] for r in ref if r["kind"] == "train"]
    assert lrs[0] == pytest.approx(10 * lrs[2]) and lrs[2] == pytest.approx(10 * lrs[4])  # two decays crossed
    assert [r["step"] for r in ref if r["kind"] == "val"] == [2, 4, 6]


def test_sigterm_then_resume_is_bit_for_bit(data_root, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "model"))
    overrides = tiny_overrides(max_steps=8, steps_per_epoch=3, lr_decay_epochs=1, renderer_every=2, val_pairs=0,
                               val_scenes=["scene-c"], threads=1)

    def cmd(run: Path, *extra: str) -> list[str]:
        return [sys.executable, "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run), *overrides, *extra]

    whole = subprocess.run(cmd(tmp_path / "whole"), env=env, capture_output=True, text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr[-2000:]
    run = tmp_path / "sig"
    returncode, err = _sigterm_after_first_step(cmd(run), env, run)
    assert returncode == 130, err[-2000:]  # stopped after its first step or few, before step 8
    stopped = json.loads((run / "state.json").read_text())["step"]
    assert 1 <= stopped < 8
    rest = subprocess.run(cmd(run, "--resume"), env=env, capture_output=True, text=True, timeout=600)
    assert rest.returncode == 0, rest.stderr[-2000:]
    _assert_same_final_state(tmp_path / "whole", run)
    assert _comparable_rows(run) == _comparable_rows(tmp_path / "whole")


def test_two_processes_keep_identical_replicas(data_root, tmp_path):
    run = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT / "model"))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run),
           *tiny_overrides(max_steps=2, renderer_every=1, val_pairs=0, threads=1, val_scenes=["scene-c"])]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["processes"] == 2 and summary["step"] == 2
    digests = summary["replica_digests"]
    assert len(digests) == 2 and digests[0] == digests[1]
    from mvdesc.training.distributed import state_digest

    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert state_digest(ckpt.model).hex() == digests[0]
    init = MVDescModel(load_config(None, tiny_overrides()).model)
    moved = [k for k, v in ckpt.model.state_dict().items() if k.startswith("renderer.") and v.dtype.is_floating_point
             and not torch.equal(v, init.state_dict()[k])]
    assert "renderer.theta" in moved  # the renderer's averaged gradients were applied on both


def test_sigterm_saves_a_checkpoint_and_a_resumable_state(data_root, tmp_path):
    run = tmp_path / "sig"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "model"))
    cmd = [sys.executable, "-m", "mvdesc.cli", "train", str(data_root), "--out", str(run),
           *tiny_overrides(max_steps=10_000, val_pairs=0, val_scenes=["scene-c"])]
    returncode, err = _sigterm_after_first_step(cmd, env, run)
    assert returncode == 130, err[-2000:]
    info = json.loads((run / "state.json").read_text())
    assert 1 <= info["step"] < 10_000 and "--resume" in err
    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == info["step"]


def test_cli_train_writes_checkpoint_curves_and_fine_tunes(data_root, tmp_path):
    runner = CliRunner()
    run = tmp_path / "run"
    args = ["train", str(data_root), "--out", str(run), *tiny_overrides(max_steps=1, plots=True, val_scenes=["scene-c"])]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    ckpt = load_checkpoint(run / "checkpoints" / "last.safetensors")
    assert ckpt.meta["steps"] == 1 and ckpt.meta["source"] == "mvdesc train"
    assert "val_inlier_ratio" in ckpt.meta["metrics"] and ckpt.meta["data"]["val_scenes"] == ["scene-c"]
    assert (run / "curves.png").stat().st_size > 1000 and (run / "viewpoints.png").stat().st_size > 1000
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert {r["kind"] for r in rows} == {"train", "val"}
    for r in rows:  # the metric-loss part is logged under the loss's own name
        if r["kind"] == "train":
            assert r["loss_name"] == ckpt.meta["config"]["loss"] and r["metric"] <= r["loss"] + 1e-6
    assert runner.invoke(app, args).exit_code == 2  # the run exists: --resume or another --out
    res = runner.invoke(app, ["train", str(data_root), "--out", str(run), "--resume", "max_steps=2", "progress=false",
                              "model.net.fusion=max"])
    assert res.exit_code == 2 and "model settings" in res.output
    bad = runner.invoke(app, ["train", str(data_root), "--out", str(tmp_path / "bad"), "lr=abc"])
    assert bad.exit_code == 2 and "bad_config" in bad.output
    # fine-tuning starts from the given weights and keeps their model config
    torch.manual_seed(3)
    start = MVDescModel(load_config(None, tiny_overrides()).model)
    init = tmp_path / "start.safetensors"
    save_checkpoint(start, init, {"trained_on": "nothing"})
    ft = tmp_path / "ft"
    res = runner.invoke(app, ["train", str(data_root), "--out", str(ft), "--init", str(init),
                              *[o for o in tiny_overrides(max_steps=1, lr=1e-6, renderer_lr=0.0, val_pairs=0)
                                if not o.startswith("model.")]])
    assert res.exit_code == 0, res.output
    tuned = load_checkpoint(ft / "checkpoints" / "last.safetensors")
    assert tuned.meta["init"]["path"] == str(init) and tuned.model.cfg == start.cfg
    w0, w1 = start.state_dict()["cnn.layer1.conv.weight"], tuned.model.state_dict()["cnn.layer1.conv.weight"]
    assert 0 < float((w1 - w0).abs().max()) < 1e-5  # one tiny step away from the initial weights
    res = runner.invoke(app, ["train", str(data_root), "--out", str(tmp_path / "ft2"), "--init", str(init),
                              "model.net.fusion=max"])
    assert res.exit_code == 2 and "--init" in res.output


def test_low_overlap_weighting_and_validation_resume_bit_for_bit(data_root, tmp_path):
    # every toy pair counts as low-overlap (low_overlap 1): weighted orders, a second validation
    # set of its own pairs, a validation before the first step; stopped at step 3, resumed to 4
    cfg = tiny(steps_per_epoch=2, epochs=2, renderer_every=2, val_pairs=1, val_every=2, low_overlap=1.0,
               low_overlap_weight=3.0, val_low_pairs=1, val_at_start=True)
    whole = train(data_root, tmp_path / "whole", cfg)
    assert whole["step"] == 4
    val = [r for r in _comparable_rows(tmp_path / "whole") if r["kind"] == "val"]
    assert [r["step"] for r in val] == [0, 2, 4]
    assert all(r["val_pairs"] == 1 and r["val_low_pairs"] == 1 and 0 <= r["val_low_inlier_ratio"] <= 1 for r in val)
    data = load_training_data(data_root, cfg, tmp_path / "cache")
    weights = train_weights(cfg, data)
    assert weights is not None and np.all(weights == 3.0)
    orders = [epoch_order(len(data.train), e, cfg.seed, cfg.data_stream, weights) for e in range(2)]
    visited = [r["pair"] for r in _comparable_rows(tmp_path / "whole") if r["kind"] == "train"]
    assert visited == [data.train[pair_index(s, 0, 1, 2, orders[s // 2])].name for s in range(4)]
    low = low_val_pairs(data.val, choose_val_pairs(data.val, 1, cfg.seed), cfg)
    assert len(low) == 1 and low[0].name != choose_val_pairs(data.val, 1, cfg.seed)[0].name
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 3)
    assert part["interrupted"] and part["step"] == 3
    train(data_root, tmp_path / "part", cfg, resume=True)
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    assert _comparable_rows(tmp_path / "part") == _comparable_rows(tmp_path / "whole")


def test_run_config_keeps_a_resumed_runs_model(tmp_path):
    with pytest.raises(InputError) as err:
        run_config(tmp_path, None, [], resume=True)
    assert err.value.code == "state_not_found"
    assert run_config(tmp_path, None, ["lr=0.5"]).lr == 0.5


def test_training_keeps_its_thread_count_through_the_first_compiled_backward(data_root, tmp_path):
    """numba's OpenMP pool resets the process's OpenMP threads (torch's too) when it starts; the
    loop starts it before fixing torch's, so a renderer step (the compiled soft backward, maybe
    the first numba kernel of the process: the hard forward is not numba's where the ahead-of-time
    kernels are built) leaves ``threads`` in force. A fresh process: no other test started the pool."""
    code = ("import sys, torch; sys.path.insert(0, sys.argv[3]); from trainingdata import tiny; from mvdesc.training import train; "
            "train(sys.argv[1], sys.argv[2], tiny(max_steps=2, renderer_every=2, val_pairs=0, threads=1)); "
            "print(torch.get_num_threads())")
    res = subprocess.run([sys.executable, "-c", code, str(data_root), str(tmp_path / "run"), str(ROOT / "tests")],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "1"


def test_a_run_with_a_teacher_records_it_and_resumes_bit_for_bit(data_root, tmp_path):
    from mvdesc.checkpoint import load_checkpoint as load

    torch.manual_seed(11)
    base = load_config(None, tiny_overrides()).model
    teacher = tmp_path / "teacher.safetensors"
    save_checkpoint(MVDescModel(base), teacher, {"trained_on": "nothing"})
    teacher_id = load(teacher).model_id
    cfg = tiny(max_steps=2, val_pairs=0, renderer_every=1000, teacher=str(teacher), teacher_weight=0.5)
    whole = train(data_root, tmp_path / "whole", cfg)
    part = train(data_root, tmp_path / "part", cfg, should_stop=lambda step: step == 1)
    assert whole["step"] == 2 and part["step"] == 1
    train(data_root, tmp_path / "part", cfg, resume=True)
    _assert_same_final_state(tmp_path / "whole", tmp_path / "part")
    rows = [json.loads(x) for x in (tmp_path / "whole" / "metrics.jsonl").read_text().splitlines()]
    assert all(r["distill"] > 0 and r["loss"] > r["metric"] for r in rows if r["kind"] == "train")
    meta = load(tmp_path / "whole" / "checkpoints" / "last.safetensors").meta
    assert meta["teacher"] == teacher_id and meta["config"]["teacher_weight"] == 0.5
    # a teacher that draws other views cannot be compared on the student's: refused before any step
    other = tmp_path / "other.safetensors"
    save_checkpoint(MVDescModel(load_config(None, tiny_overrides(**{"model.render.image_size": 8})).model), other, {})
    with raises_code("bad_config"):
        train(data_root, tmp_path / "bad", tiny(max_steps=1, val_pairs=0, teacher=str(other)))
