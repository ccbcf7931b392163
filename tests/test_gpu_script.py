"""scripts/gpu_check.sh, the CUDA checks in one go: without CUDA every CUDA step is skipped and it
exits 0; a step that fails or runs past its limit is reported as such and the script exits 1,
with its summary JSON written either way."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "gpu_check.sh"
CUDA_STEPS = ("tests", "pair", "describe", "train", "register")


def run(tmp_path: Path, **env) -> tuple[subprocess.CompletedProcess, dict]:
    out = tmp_path / "out"
    proc = subprocess.run(["bash", str(SCRIPT)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHON": sys.executable, "OUT": str(out), "TMPDIR": str(tmp_path), **env})
    summary = json.loads((out / "gpu_check.json").read_text())
    return proc, {s["step"]: s for s in summary["steps"]}


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_without_cuda_every_cuda_step_is_skipped_and_it_exits_0(tmp_path):
    proc, steps = run(tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert tuple(steps) == CUDA_STEPS
    assert all(s["status"] == "skipped" and s["note"] == "no CUDA" for s in steps.values()), steps
    env = (tmp_path / "out" / "env.log").read_text()
    assert "cuda available False" in env and "nvidia-smi" in env
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # its scratch folder is gone


def test_a_failing_or_overlong_step_is_reported_and_it_exits_1(tmp_path):
    """The dry run on the CPU with an empty pair folder and a one-second limit on the tests: the
    tests run past their limit, describe and the training step fail; the script goes on to the end."""
    (tmp_path / "pair").mkdir()
    proc, steps = run(tmp_path, GPU_CHECK_DEVICE="cpu", GPU_CHECK_PAIR=str(tmp_path / "pair"),
                      GPU_CHECK_TIMEOUTS="tests=1 describe=120 train=120 register=120")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert steps["tests"]["status"] == "timeout" and "over 1 s" in steps["tests"]["note"]
    assert steps["pair"]["status"] == "given"
    assert steps["describe"]["status"] == "failed" and steps["train"]["status"] == "failed", steps
    assert "no such file" in (tmp_path / "out" / "describe.log").read_text()
