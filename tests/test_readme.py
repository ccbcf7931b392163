"""The README and the docs stay true: the README's Python snippet runs verbatim from the project root
(it reads ../shared), the README stays short, its shell commands name real files, make targets and
mvdesc subcommands, and every relative link in the README and docs/ points at an existing file
(and heading)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import pytest

from conftest import need

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_README_LINES = 200
# top-level folders and files of the repository a command may name (paths outside, like ../shared, are not checked)
REPO_ROOTS = ("model/", "service/", "client", "benchmarks/", "scripts/", "configs/", "deploy/", "docs/", "tests/",
              "training/", "Dockerfile", "Makefile")


def python_block(section: str) -> str:
    text = README.read_text()
    part = text[text.index(f"## {section}\n"):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


def shell_blocks(text: str) -> list[str]:
    return re.findall(r"```(?:bash|sh|shell)\n(.*?)```", text, re.S)


def shell_commands(block: str) -> list[list[str]]:
    """The block's commands as token lists: continuation lines joined, comments dropped, split at ; && || |."""
    commands = []
    for line in block.replace("\\\n", " ").splitlines():
        tokens = shlex.split(line, comments=True)
        current: list[str] = []
        for tok in tokens + [";"]:
            if tok in (";", "&&", "||", "|"):
                if current:
                    commands.append(current)
                current = []
            else:
                current.append(tok)
    return commands


@lru_cache(maxsize=1)
def make_targets() -> frozenset[str]:
    text = (ROOT / "Makefile").read_text()
    return frozenset(m.group(1) for m in re.finditer(r"^([A-Za-z0-9_-]+)\s*:(?!=)", text, re.M))


@lru_cache(maxsize=1)
def mvdesc_subcommands() -> frozenset[str]:
    """The subcommands `mvdesc --help` lists (the venv's console script, else the module)."""
    script = Path(sys.executable).parent / "mvdesc"
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "mvdesc.cli"]
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    out = subprocess.run(cmd + ["--help"], capture_output=True, text=True, timeout=120, env=env, cwd=ROOT).stdout
    section = out[out.index("Commands"):]
    names = re.findall(r"^[│|]?\s+([a-z][a-z0-9-]*)\s{2,}\S", section, re.M)
    assert names, out
    return frozenset(names)


def repo_paths(tokens: list[str]) -> list[str]:
    paths = []
    for tok in tokens:
        value = tok.split("=", 1)[1] if tok.startswith("--") and "=" in tok else tok
        if value.startswith("./"):
            value = value[2:]
        if value.startswith(REPO_ROOTS) and not any(c in value for c in "*$<>"):
            paths.append(value.rstrip("/"))
    return paths


def check_command(tokens: list[str]) -> list[str]:
    """What is wrong with one README command (an empty list when nothing is)."""
    problems = []
    prog = Path(tokens[0]).name
    if prog == "make":
        targets = [t for t in tokens[1:] if not t.startswith("-") and "=" not in t]
        problems += [f"make {t}: no such Makefile target" for t in targets if t not in make_targets()]
    elif prog == "mvdesc":
        if len(tokens) < 2 or tokens[1] not in mvdesc_subcommands():
            problems.append(f"{' '.join(tokens[:2])}: not an mvdesc subcommand")
    elif prog.startswith("python"):
        if len(tokens) > 2 and tokens[1] == "-m":
            module = ROOT / tokens[2].replace(".", "/")
            installed = tokens[2].split(".")[0] in ("mvdesc", "mvdesc_service", "mvdesc_client", "pytest", "pip")
            if not installed and not (module.with_suffix(".py").exists() or (module / "__init__.py").exists()):
                problems.append(f"python -m {tokens[2]}: no such module in the repository")
    problems += [f"{p}: no such file" for p in repo_paths(tokens) if not (ROOT / p).exists()]
    return problems


def test_python_block_is_found():
    code = python_block("Python")
    assert "register_clouds" in code and "../shared/" in code
    compile(code, "README.md", "exec")


def test_readme_is_short():
    lines = README.read_text().count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines; keep it to {MAX_README_LINES} (details go to docs/)"


def test_readme_keeps_the_two_commands():
    blocks = "\n".join(shell_blocks(README.read_text()))
    first = [c[:2] for c in shell_commands(blocks)]
    assert ["make", "demo"] in first and ["make", "test"] in first  # .ci/run runs `make test`


def test_readme_shell_commands_name_real_things():
    problems = []
    for block in shell_blocks(README.read_text()):
        for tokens in shell_commands(block):
            problems += check_command(tokens)
    assert not problems, "\n".join(problems)


def heading_anchors(path: Path) -> set[str]:
    """GitHub's anchors of a Markdown file's headings (fenced blocks skipped, repeats numbered)."""
    anchors: set[str] = set()
    seen: dict[str, int] = {}
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    for m in re.finditer(r"^#{1,6}\s+(.*?)\s*#*\s*$", text, re.M):
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def doc_files() -> list[Path]:
    return [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "training").glob("*/README.md"))]


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_at_existing_files(doc):
    if not doc.exists():
        pytest.skip(f"{doc.name} is absent")
    text = re.sub(r"^```.*?^```", "", doc.read_text(), flags=re.S | re.M)
    problems = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # http:, https:, mailto:
        file_part, _, anchor = target.partition("#")
        dest = (doc.parent / file_part).resolve() if file_part else doc
        if not dest.exists():
            problems.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in heading_anchors(dest):
            problems.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert not problems, "\n".join(problems)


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
