"""The house has one direction of dependency: no import circles in planner/ or server/
(every import counts, also those inside functions and under TYPE_CHECKING), planner/
never imports server/, and no module in planner/ is over 500 lines."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planner", "server")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules `path` imports, wherever in the file the import stands."""
    name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    package = name.rsplit(".", 1)[0] if not name.endswith("__init__") else name[:-9]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in modules else base)
    return {m for m in out if m in modules}


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: _imports(p, mods) - {m} for m, p in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_module_graph_has_no_import_circle():
    graph = _graph()
    assert len(graph) > 40 and "planner.planners.base" in graph["planner.contract.scenario"]
    assert _cycles(graph) == []


def test_the_cycle_check_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_library_never_imports_the_server():
    bad = {m: sorted(d for d in deps if d.startswith("server"))
           for m, deps in _graph().items() if m.startswith("planner")}
    assert {m: d for m, d in bad.items() if d} == {}


def test_every_module_imports():
    """Every module of planner/ and server/ imports (one test for all of them: a module
    that fails is named with its error)."""
    failed = {}
    names = sorted(m for m in _modules() if not m.endswith("__main__"))
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as exc:  # every failure named, not only the first
            failed[name] = f"{type(exc).__name__}: {exc}"
    assert len(names) > 100 and failed == {}


def test_no_library_module_is_over_500_lines():
    long = {m: n for m, p in _modules().items() if m.startswith("planner")
            and (n := len(p.read_text().splitlines())) > 500}
    assert long == {}
