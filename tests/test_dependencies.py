"""Every third-party package the code imports is declared in pyproject.toml: planner/ and
server/ in the dependencies or an optional feature's extra (a plain `pip install .` must
not lose a feature to a package that only arrived through another one), tests/ and
bench/ in those or the dev extra; and the version is written in one place."""

from __future__ import annotations

import ast
import functools
import re
import sys
import tomllib
from importlib.metadata import packages_distributions, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = {"planner", "server", "tests", "bench", "__future__"}  # bench: bench/ scripts


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared(groups: set[str]) -> set[str]:
    """Distribution names of pyproject's dependencies and of these extras."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra, items in project.get("optional-dependencies", {}).items():
        if extra in groups:
            reqs += items
    return {_norm(re.match(r"[A-Za-z0-9._-]+", r).group()) for r in reqs}


def _imported(folders: tuple[str, ...]) -> dict[str, str]:
    """Top-level third-party modules imported anywhere in these folders (at module
    level or inside functions), each with one file that imports it."""
    out: dict[str, str] = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in OURS | _local(folder):
                        out.setdefault(top, str(path.relative_to(ROOT)))
    return out


@functools.cache
def _local(folder: str) -> set[str]:
    """The folder's own modules, which its scripts import as top-level names (bench/ is
    on sys.path when a benchmark runs), and the folder itself as a package."""
    return {folder} | {p.stem for p in (ROOT / folder).glob("*.py")}


@functools.cache
def _distributions() -> dict[str, list[str]]:
    return packages_distributions()


def _undeclared(folders: tuple[str, ...], groups: set[str]) -> dict[str, str]:
    declared = _declared(groups)
    dists = _distributions()
    missing = {}
    for module, where in _imported(folders).items():
        names = {_norm(d) for d in dists.get(module, [])}
        if not names & declared:
            missing[module] = f"{where} (distribution {sorted(names) or 'not installed'})"
    return missing


def test_the_library_and_the_server_import_only_declared_packages():
    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                 ["optional-dependencies"]) - {"dev"}
    assert _imported(("planner",)).keys() >= {"numpy", "yaml", "pydantic"}
    assert _undeclared(("planner", "server"), extras) == {}


def test_the_tests_and_benchmarks_import_only_declared_packages():
    everything = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                     ["optional-dependencies"])
    assert _undeclared(("tests", "bench"), everything) == {}


def test_an_undeclared_import_is_found():
    """The check itself: without the dev extra the tests' own packages are undeclared."""
    assert _undeclared(("tests",), set()).keys() >= {"pytest", "hypothesis", "PIL"}


def test_the_version_is_written_once():
    import planner

    text = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and not re.search(r"^version\s*=", text, re.M)
    assert version("auv-sandbox") == planner.__version__
