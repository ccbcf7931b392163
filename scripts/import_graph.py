"""The import graph of the ``mvdesc`` package, read from the source with ``ast`` (nothing is imported).

* module-level imports: what runs when a module is imported (a submodule's parent packages
  count too, since importing ``mvdesc.io.atomic`` runs ``mvdesc/io/__init__.py`` first; imports
  under a module-level ``if``/``try``/``with`` count, ``if TYPE_CHECKING:`` included);
* imports inside functions (lazy: run when the function is called), listed apart.

Both kinds together (:func:`all_imports`) make the graph that must have no cycle: a lazy import
cannot make an import-time cycle, but a circle through one still means two modules need each
other, so neither can be understood, tested or moved without the other.

``python scripts/import_graph.py`` prints the cycle check and rewrites the generated part of
``docs/structure.md`` (a mermaid diagram of the rooms and a table of every module's imports).
``tests/test_structure.py`` uses the same functions.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / "model" / "mvdesc"
DOC = ROOT / "docs" / "structure.md"
BEGIN, END = "<!-- import-graph:begin (scripts/import_graph.py) -->", "<!-- import-graph:end -->"


def module_files(package_dir: Path = PACKAGE_DIR) -> dict[str, Path]:
    """``{dotted module name: file}`` of every module of the package (packages by their ``__init__``)."""
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_package(name: str, files: dict[str, Path]) -> bool:
    return name in files and files[name].name == "__init__.py"


def _resolve(module: str, node: ast.ImportFrom | ast.Import, files: dict[str, Path]) -> list[str]:
    """The package's modules that one import statement in ``module`` names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in files]
    if node.level:
        base = module.split(".") if _is_package(module, files) else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target not in files:
        return []
    # `from pkg import sub` imports the submodule pkg.sub when there is one
    subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in files]
    return subs if subs and len(subs) == len(node.names) else [target] + subs


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph(package_dir: Path = PACKAGE_DIR) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level imports, lazy imports): ``{module: {imported modules of the package}}``.
    Module-level edges include the parent packages of every module imported from outside
    them, as the interpreter runs those first; lazy edges name only the modules imported
    (:func:`all_imports` adds their parents) and leave out what the module-level ones hold."""
    files = module_files(package_dir)
    eager: dict[str, set[str]] = {m: set() for m in files}
    lazy: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        tree = ast.parse(path.read_text(), str(path))
        top = set(id(n) for n in tree.body)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            targets = _resolve(module, node, files)
            at_import_time = id(node) in top or _in_module_level_block(tree, node)
            for t in targets:
                if at_import_time:
                    # a parent package runs first, unless the importer is inside it (then it is running already)
                    eager[module].update([t] + [p for p in _parents(t) if not module.startswith(p + ".")])
                else:
                    lazy[module].add(t)
        eager[module].discard(module)
        lazy[module] -= eager[module] | {module}
    return eager, lazy


def all_imports(eager: dict[str, set[str]], lazy: dict[str, set[str]]) -> dict[str, set[str]]:
    """Every import of each module, module-level and inside functions, with the parent packages
    a lazy import runs (those outside the importer): the graph that must have no cycle."""
    out = {m: set(ts) for m, ts in eager.items()}
    for m, ts in lazy.items():
        out.setdefault(m, set()).update(ts, (p for t in ts for p in _parents(t) if not m.startswith(p + ".")))
        out[m].discard(m)
    return out


def _in_module_level_block(tree: ast.Module, node: ast.AST) -> bool:
    """Whether ``node`` runs at import time inside a module-level ``if``/``try``/``with``."""
    for stmt in tree.body:
        if isinstance(stmt, (ast.If, ast.Try, ast.With)):
            for sub in ast.walk(stmt):
                if sub is node:
                    return True
    return False


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]`` of ``graph``, or None when it has none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module that importing ``start`` imports (transitively), ``start`` excluded."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for nxt in graph.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    seen.discard(start)
    return seen


# ---------------------------------------------------------------------------- the document

# the rooms of the diagram: a module belongs to the first prefix it starts with
ROOMS = [
    ("cli", "mvdesc.cli"), ("evaluation", "mvdesc.evaluation"), ("training", "mvdesc.training"),
    ("synth", "mvdesc.synth"), ("fusion", "mvdesc.fusion"), ("pipeline", "mvdesc.pipeline"),
    ("registration", "mvdesc.registration"), ("protocol", "mvdesc.protocol"), ("baselines", "mvdesc.baselines"), ("inference", "mvdesc.inference"),
    ("engines", "mvdesc.engines"), ("checkpoint", "mvdesc.checkpoint"), ("network", "mvdesc.network"),
    ("losses", "mvdesc.losses"), ("render", "mvdesc.render"), ("config", "mvdesc.config"),
    ("devices", "mvdesc.devices"), ("threedmatch", "mvdesc.threedmatch"), ("io", "mvdesc.io"), ("ops", "mvdesc.ops"),
    ("pointcloud", "mvdesc.pointcloud"), ("_open3d", "mvdesc._open3d"), ("log", "mvdesc.log"), ("errors", "mvdesc.errors"),
]


def room_of(module: str) -> str | None:
    for room, prefix in ROOMS:
        if module == prefix or module.startswith(prefix + "."):
            return room
    return None  # the root package


def room_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph collapsed to rooms (edges inside a room and to the root package dropped)."""
    out: dict[str, set[str]] = {r: set() for r, _ in ROOMS}
    for a, targets in graph.items():
        ra = room_of(a)
        for b in targets:
            rb = room_of(b)
            if ra and rb and ra != rb:
                out[ra].add(rb)
    return out


def _transitive_reduction(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The edges not implied by longer paths (a readable diagram of an acyclic graph)."""
    return {a: {b for b in bs if not any(b in reachable(graph, c) for c in bs - {b})} for a, bs in graph.items()}


def document(eager: dict[str, set[str]], lazy: dict[str, set[str]]) -> str:
    """The generated part of docs/structure.md."""
    both = all_imports(eager, lazy)
    cycle = find_cycle(both)
    rooms = _transitive_reduction(room_graph(eager))
    full = room_graph(eager)
    every = room_graph(both)
    lines = [BEGIN, "", "Rooms and what they import at import time (`A --> B`: a module of A imports one of B;",
             "edges implied by longer paths are left out) and, dotted, what they import only inside functions",
             "(`A -.-> B`, left out where a path of either kind of import already leads from A to B):", "",
             "```mermaid", "graph TD"]
    for a, _ in ROOMS:
        for b in sorted(rooms[a]):
            lines.append(f"    {a.strip('_')} --> {b.strip('_')}")
        for b in sorted(every[a] - full[a]):
            if not any(b in reachable(every, c) for c in every[a] - {b}):
                lines.append(f"    {a.strip('_')} -.-> {b.strip('_')}")
    lines += ["```", "",
              f"Import cycles among the {len(eager)} modules, counting imports inside functions too "
              "(module-level imports and lazy ones, parents included): "
              + ("**none**." if cycle is None else "**" + " -> ".join(cycle) + "**."), "",
              "| module | imports at import time (package modules, parent packages left out) | lazy (inside functions) |",
              "| --- | --- | --- |"]
    for m in sorted(eager):
        own = sorted(t for t in eager[m] if t not in _parents(m) and not any(t in _parents(u) for u in eager[m]))
        short = lambda names: ", ".join(f"`{n.removeprefix('mvdesc.')}`" for n in names) or "–"  # noqa: E731
        lines.append(f"| `{m}` | {short(own)} | {short(sorted(lazy[m]))} |")
    lines += ["", END]
    return "\n".join(lines)


def main() -> int:
    eager, lazy = import_graph()
    cycle = find_cycle(all_imports(eager, lazy))
    print(f"{len(eager)} modules; import cycle (imports inside functions counted): {' -> '.join(cycle) if cycle else 'none'}")
    for room in ("mvdesc.training",):
        bad = sorted({t for m in eager if m.startswith(room) for t in reachable(eager, m) | lazy[m]
                      if t.startswith(("mvdesc.evaluation", "mvdesc.fusion"))})
        print(f"{room} imports (transitively) evaluation or fusion: {', '.join(bad) or 'no'}")
    text = DOC.read_text() if DOC.is_file() else f"{BEGIN}\n{END}\n"
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    DOC.write_text(head + document(eager, lazy) + tail)
    print(f"wrote {DOC.relative_to(ROOT)}")
    return 1 if cycle else 0


if __name__ == "__main__":
    sys.exit(main())
