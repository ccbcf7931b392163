"""The README's Python snippet runs verbatim from the project root (it reads ../shared)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import need

ROOT = Path(__file__).resolve().parents[1]


def python_block(section: str) -> str:
    text = (ROOT / "README.md").read_text()
    part = text[text.index(f"## {section}\n"):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


def test_python_block_is_found():
    code = python_block("Python")
    assert "register_clouds" in code and "../shared/" in code
    compile(code, "README.md", "exec")


@pytest.mark.slow  # describes 2 x 250 keypoints of the 258k-point fragments: minutes on 2 shared cores
@pytest.mark.shared
def test_readme_python_snippet_runs_verbatim():
    shared = ROOT.parent / "shared"  # the snippet's own relative paths, not $MVDESC_SHARED
    need(shared / "weights" / "mvdesc-3dmatch", shared / "data" / "3dmatch" / "fragments" / "7-scenes-redkitchen")
    proc = subprocess.run([sys.executable, "-c", python_block("Python")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    first = proc.stdout.splitlines()[0].split()
    # success, reason, transform_source: ICP's pose ("icp") by default, RANSAC's when ICP was set aside
    assert first[0] in ("True", "False") and first[2] in ("icp", "ransac", "none"), proc.stdout
    assert (first[0] == "True") == (first[1] == "None"), proc.stdout
