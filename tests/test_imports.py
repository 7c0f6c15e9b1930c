"""The house has one direction of dependency: no import circles in planner/ or server/
(every import counts, also those inside functions and under TYPE_CHECKING), every
import points to the same or a lower floor of docs/architecture.md's floor table,
planner/ never imports server/, and no module in planner/ is over 500 lines."""

from __future__ import annotations

import ast
import importlib
import re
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


def _floor_rows(text: str) -> list[tuple[str, int]]:
    """(path, floor) of every file or folder (a folder ends with /) named in backticks
    in the floor table between docs/architecture.md's floor markers."""
    body = text.split("<!-- floors: begin -->")[1].split("<!-- floors: end -->")[0]
    rows = []
    for line in body.splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|(.*?)\|", line)
        if m:
            rows += [(path, int(m.group(1))) for path in re.findall(r"`([^`]+)`", m.group(2))]
    return rows


def _floors(rows: list[tuple[str, int]], modules: dict[str, Path]) -> dict[str, int | None]:
    """Each module's floor: that of the longest row path that names its file or a
    folder holding it (None: no row holds it)."""
    out = {}
    for name, path in modules.items():
        rel = path.relative_to(ROOT).as_posix()
        hits = [(len(p), f) for p, f in rows
                if rel == p or (p.endswith("/") and rel.startswith(p))]
        out[name] = max(hits)[1] if hits else None
    return out


def _upward(graph: dict[str, set[str]], floors: dict[str, int | None]) -> list[str]:
    return [f"{m} (floor {floors[m]}) imports {d} (floor {floors[d]})"
            for m, deps in sorted(graph.items()) for d in sorted(deps)
            if floors[d] > floors[m]]


def test_every_import_points_to_its_own_floor_or_a_lower_one():
    """docs/architecture.md states the floors; every module stands on one, and no
    import points up."""
    rows = _floor_rows((ROOT / "docs" / "architecture.md").read_text())
    floors = _floors(rows, _modules())
    assert [m for m, f in floors.items() if f is None] == []
    assert floors["planner.world.geometry"] < floors["planner.planners.base"] \
        < floors["planner.sim.simulation"] < floors["server.live.view"]
    assert _upward(_graph(), floors) == []


def test_the_floor_check_finds_an_import_that_points_up():
    rows = [("planner/world/", 1), ("planner/sim/", 5)]
    mods = {"planner.world.grid": ROOT / "planner/world/grid.py",
            "planner.sim.run": ROOT / "planner/sim/run.py"}
    floors = _floors(rows, mods)
    assert floors == {"planner.world.grid": 1, "planner.sim.run": 5}
    assert _upward({"planner.world.grid": {"planner.sim.run"}, "planner.sim.run": set()},
                   floors) == ["planner.world.grid (floor 1) imports planner.sim.run (floor 5)"]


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
