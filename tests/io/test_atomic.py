"""The one atomic writer (mvdesc.io.atomic): whole files or none, for bytes, arrays and safetensors."""

from __future__ import annotations

import numpy as np
import pytest

from mvdesc.io.atomic import atomic_write, save_npy, save_npz, write_bytes, write_text


def test_writers_leave_only_the_target(tmp_path):
    write_bytes(tmp_path / "a.bin", b"abc")
    write_text(tmp_path / "b.txt", "héllo\n")
    save_npy(tmp_path / "c.npy", np.arange(5))
    save_npz(tmp_path / "d.npz", x=np.ones(3), y=np.zeros(2))
    assert (tmp_path / "a.bin").read_bytes() == b"abc"
    assert (tmp_path / "b.txt").read_text(encoding="utf-8") == "héllo\n"
    assert np.array_equal(np.load(tmp_path / "c.npy"), np.arange(5))
    z = np.load(tmp_path / "d.npz")
    assert np.array_equal(z["x"], np.ones(3)) and np.array_equal(z["y"], np.zeros(2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.txt", "c.npy", "d.npz"]


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "state.bin"
    write_bytes(target, b"old")

    def half(tmp):
        tmp.write_bytes(b"ne")
        raise OSError("disk full")

    with pytest.raises(OSError):
        atomic_write(target, half)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["state.bin"]


def test_mode_and_safetensors(tmp_path):
    import torch
    from safetensors.torch import load_file, save_file

    path = tmp_path / "w.safetensors"
    atomic_write(path, lambda tmp: save_file({"t": torch.arange(3)}, str(tmp)), mode=0o644)
    assert path.stat().st_mode & 0o777 == 0o644 and load_file(str(path))["t"].tolist() == [0, 1, 2]
