"""The package's structure (docs/structure.md): no import cycle inside ``mvdesc``, and training
reads its data without evaluation or the fusion kernels. Read from the source with ``ast``
(scripts/import_graph.py); imports inside functions are lazy and do not count for cycles,
but training may not name evaluation or the fusion kernels even there."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _graph_module():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "scripts" / "import_graph.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


G = _graph_module()


def test_no_import_cycle_in_mvdesc():
    eager, _ = G.import_graph()
    assert len(eager) > 50  # the whole package was read
    assert G.find_cycle(eager) is None


def test_cycle_finder_finds_a_cycle():
    assert G.find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert G.find_cycle({"a": {"b"}, "b": set()}) is None


def test_training_imports_neither_evaluation_nor_the_fusion_kernels():
    eager, lazy = G.import_graph()
    forbidden = ("mvdesc.evaluation", "mvdesc.fusion")
    for module in (m for m in eager if m.startswith("mvdesc.training")):
        reached = G.reachable(eager, module) | lazy[module]
        assert not [t for t in reached if t.startswith(forbidden)], module


def test_cloud_module_is_gone():
    eager, _ = G.import_graph()
    assert "mvdesc.cloud" not in eager and "mvdesc.fusion.kernels" in eager and "mvdesc.io.ply" in eager


def test_structure_doc_is_current():
    eager, lazy = G.import_graph()
    assert G.document(eager, lazy) in (ROOT / "docs" / "structure.md").read_text(), \
        "docs/structure.md is stale: run python scripts/import_graph.py"
