"""The package's structure (docs/structure.md): no import cycle inside ``mvdesc``, counting imports
inside functions as well as module-level ones; training reads its data without evaluation or the
fusion kernels, even lazily; and no Python module of the repository is over 500 lines. Imports are
read from the source with ``ast`` (scripts/import_graph.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500
# the folders whose modules the line limit covers (generated data, none of it .py, is not read)
CODE_DIRS = ("model/mvdesc", "service", "client", "tests", "benchmarks", "scripts")


def _graph_module():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "scripts" / "import_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


G = _graph_module()


def test_no_import_cycle_in_mvdesc():
    eager, lazy = G.import_graph()
    assert len(eager) > 50  # the whole package was read
    assert G.find_cycle(G.all_imports(eager, lazy)) is None


def test_cycle_finder_finds_a_cycle():
    assert G.find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert G.find_cycle({"a": {"b"}, "b": set()}) is None


def _package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


def test_a_cycle_through_lazy_imports_is_found(tmp_path):
    """Module-level and in-function imports mixed: a circle closed by a lazy import, one closed
    only through the parent package a lazy import runs, and none where a lazy edge leads on
    without coming back."""
    pkg = _package(tmp_path / "one", {
        "pkg/__init__.py": "",
        "pkg/a.py": "from pkg import b\n",
        "pkg/b.py": "def f():\n    from pkg.c import g\n    return g\n",
        "pkg/c.py": "import pkg.a\n\n\ndef g():\n    pass\n",
    })
    eager, lazy = G.import_graph(pkg)
    assert eager["pkg.a"] == {"pkg.b"} and lazy["pkg.b"] == {"pkg.c"} and eager["pkg.c"] == {"pkg.a"}
    assert G.find_cycle(eager) is None  # no import-time cycle...
    assert G.find_cycle(G.all_imports(eager, lazy)) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]  # ...but a circle

    pkg = _package(tmp_path / "parent", {
        "pkg/__init__.py": "",
        "pkg/a.py": "def f():\n    from pkg.sub.x import y\n    return y\n",
        "pkg/sub/__init__.py": "from pkg import a\n",
        "pkg/sub/x.py": "y = 1\n",
    })
    eager, lazy = G.import_graph(pkg)
    assert lazy["pkg.a"] == {"pkg.sub.x"} and "pkg.sub" in G.all_imports(eager, lazy)["pkg.a"]
    assert G.find_cycle(G.all_imports(eager, lazy)) == ["pkg.a", "pkg.sub", "pkg.a"]

    pkg = _package(tmp_path / "none", {
        "pkg/__init__.py": "",
        "pkg/a.py": "from pkg import b\n\n\ndef f():\n    import pkg.c\n",
        "pkg/b.py": "def f():\n    from pkg import c\n",
        "pkg/c.py": "",
    })
    eager, lazy = G.import_graph(pkg)
    assert lazy["pkg.a"] == {"pkg.c"} and lazy["pkg.b"] == {"pkg.c"}
    assert G.find_cycle(G.all_imports(eager, lazy)) is None


def test_training_imports_neither_evaluation_nor_the_fusion_kernels():
    eager, lazy = G.import_graph()
    forbidden = ("mvdesc.evaluation", "mvdesc.fusion")
    for module in (m for m in eager if m.startswith("mvdesc.training")):
        reached = G.reachable(eager, module) | lazy[module]
        assert not [t for t in reached if t.startswith(forbidden)], module


def test_cloud_module_is_gone():
    eager, _ = G.import_graph()
    assert "mvdesc.cloud" not in eager and "mvdesc.fusion.kernels" in eager and "mvdesc.io.ply" in eager


def test_no_module_is_over_500_lines():
    files = [p for d in CODE_DIRS for p in (ROOT / d).rglob("*.py") if "__pycache__" not in p.parts]
    assert len(files) > 100  # every folder was read
    long = {str(p.relative_to(ROOT)): n for p in files if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split them by what they do): {long}"


def test_structure_doc_is_current():
    eager, lazy = G.import_graph()
    assert G.document(eager, lazy) in (ROOT / "docs" / "structure.md").read_text(), \
        "docs/structure.md is stale: run python scripts/import_graph.py"
