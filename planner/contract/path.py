"""Dotted scenario paths, the sweep syntax's scenario keys: `environment.current.velocity`,
`sensing.noise.range_sigma`, `obstacles[2].radius`. Pure functions on decoded JSON."""

from __future__ import annotations

import copy
from typing import Any

MAX_PATH_PARTS = 16


def is_scenario_path(key: str) -> bool:
    """True for a sweep key that names a scenario field ('environment.current.velocity',
    'obstacles[2].radius'), not a planner parameter (planner parameters have no dots)."""
    return "." in key or "[" in key


def _path_parts(path: str) -> list[str | int]:
    parts: list[str | int] = []
    for chunk in path.split("."):
        name, _, rest = chunk.partition("[")
        if name:
            parts.append(name)
        while rest:
            index, sep, rest = rest.partition("]")
            if not sep or not index.isdigit() or (rest and not rest.startswith("[")):
                raise ValueError(f"{path}: malformed index in '{chunk}'")
            parts.append(int(index))
            rest = rest[1:]
        if not chunk:
            raise ValueError(f"{path}: expected a dotted field path such as "
                             "'environment.current.velocity'")
    if not parts or len(parts) > MAX_PATH_PARTS or any(p == "" for p in parts):
        raise ValueError(f"{path}: expected a dotted field path such as "
                         "'environment.current.velocity'")
    return parts


def apply_scenario_path(scenario: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A copy of the scenario dict with the field at dotted `path` set to `value`
    ('environment.current.velocity', 'sensing.noise.range_sigma', 'obstacles[2].radius'
    or 'obstacles.2.radius'). Missing objects on the way are created; the input is not
    changed and the result is not validated (parse it). Raises ValueError naming the
    path when it runs through a value that is not an object or a list, or past a
    list's end."""
    out = copy.deepcopy(scenario)
    set_scenario_path(out, path, value)
    return out


def set_scenario_path(scenario: dict[str, Any], path: str, value: Any) -> None:
    """`apply_scenario_path` in place: sets a copy of `value` at `path` in `scenario` (so
    that setting many paths costs one copy of the scenario, not one a path)."""
    parts = _path_parts(path)
    node: Any = scenario
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if isinstance(node, list):
            if isinstance(part, str) and part.isdigit():
                part = int(part)
            if not isinstance(part, int) or part >= len(node):
                raise ValueError(f"{path}: no element {part} in a list of {len(node)}")
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise ValueError(f"{path}: {parts[k - 1] if k else '(root)'} is not a list")
        else:
            raise ValueError(f"{path}: {parts[k - 1]} is not an object")
        if last:
            node[part] = copy.deepcopy(value)
        else:
            if isinstance(node, dict) and node.get(part) is None:
                node[part] = {}
            node = node[part]
