"""Decoded JSON values that no scenario file can hold: nesting deeper than a limit,
strings or keys with a lone surrogate (not UTF-8: they cannot be stored or sent), and
non-finite numbers (NaN, Infinity). One check, used by the scenario model and by the
REST API on every JSON body."""

from __future__ import annotations

import json
import math
from typing import Any

MAX_JSON_DEPTH = 64  # nesting of free-form values (metadata, planner.params)


def _show_key(key: str) -> str:
    return key.encode("utf-8", "backslashreplace").decode("utf-8")


def path_join(path: str, part: str | int) -> str:
    if isinstance(part, int):
        return f"{path}[{part}]"
    part = _show_key(part)
    return f"{path}.{part}" if path else part


def _lone_surrogate(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def json_value_errors(value: Any, where: str = "", max_depth: int = MAX_JSON_DEPTH,
                      limit: int = 5) -> list[str]:
    """Parts of a decoded JSON value no scenario file can hold, as 'field: problem':
    nesting deeper than `max_depth`, strings or keys with a lone surrogate ("\\ud800",
    not UTF-8), and non-finite numbers (NaN, Infinity). Iterative: any depth is safe."""
    out: list[str] = []
    stack: list[tuple[Any, str, int]] = [(value, where, 0)]
    while stack and len(out) < limit:
        v, path, depth = stack.pop()
        if isinstance(v, dict | list | tuple):
            if depth >= max_depth:
                out.append(f"{path or '(root)'}: nested more than {max_depth} levels deep")
                continue
            items = v.items() if isinstance(v, dict) else enumerate(v)
            for k, sub in reversed(list(items)):
                if isinstance(k, str) and _lone_surrogate(k):
                    out.append(f"{path_join(path, k)}: the key is not valid UTF-8 text "
                               "(a lone surrogate such as \\ud800)")
                    continue
                stack.append((sub, path_join(path, k), depth + 1))
        elif isinstance(v, str):
            if _lone_surrogate(v):
                out.append(f"{path or '(root)'}: not valid UTF-8 text (a lone surrogate such "
                           "as \\ud800)")
        elif isinstance(v, float) and not math.isfinite(v):
            out.append(f"{path or '(root)'}: {v} is not a finite number")
    return out


def plain_json(data: Any) -> Any:
    """`data` unchanged when it is plain JSON, else ValueError naming the first problem: the
    body of the models' before-validators (the scenario file and the REST job body)."""
    problems = json_value_errors(data)
    if problems:
        raise ValueError(problems[0])
    return data


def split_assignment(spec: str, form: str = "NAME=VALUE") -> tuple[str, str]:
    """'NAME=VALUE' -> (NAME, VALUE), NAME stripped; a ValueError naming `--param` and the
    expected `form` when the '=' or the name is missing (the command line's forms)."""
    if "=" not in spec:
        raise ValueError(f"--param {spec!r}: expected {form}")
    name, value = spec.split("=", 1)
    name = name.strip()
    if not name:
        raise ValueError(f"--param {spec!r}: empty parameter name")
    return name, value


def json_or_text(value: str) -> Any:
    """A command-line value: JSON when it parses (numbers, true, null, lists), else the text."""
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value
