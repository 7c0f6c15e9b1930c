"""Comparison runs: several planners on one scenario, parameter sweeps and seeded
batches over generated worlds, run in a process pool (method page, section 5).

Runs go through planner/sim/run.py (`run_to_end`, the sweep expander and the pool); this
module builds the comparison's tasks and turns rows into statistics, tables and files.
Every run is independent and seeded by its scenario, so a batch gives the same numbers
in any order and on any number of workers. Only the wall-clock fields (`TIMING_KEYS`)
differ between repeats.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from planner.contract.jsonvalue import json_or_text, split_assignment
from planner.contract.scenario import Scenario
from planner.sim.bounds import COMPARISON_PLANNERS  # noqa: E402,F401
from planner.sim.run import (  # noqa: F401  (the names code written against compare uses)
    MAX_RUNS,
    MAX_WORKERS,
    TIMING_KEYS,
    WALL_LIMIT_S,
    RunTask,
    default_workers,
    deterministic,
    run_tasks,
    run_to_end,
    sweep,
)

METRIC_COLUMNS = ("planner", "status", "reached", "collided", "min_clearance", "path_length",
                  "travel_time", "steps", "infeasible_steps", "step_time_ms", "field_updates",
                  "wall_time_s")

Task = RunTask  # one run (planner/sim/run.py); the old name stays importable
run_task = run_to_end


# -- tasks -------------------------------------------------------------------------------
def compare_tasks(scenario: Scenario, planners: Iterable[str], keep_trajectory: bool = False
                  ) -> list[Task]:
    """One run per planner on the scenario, each with its default parameters (the
    scenario's own for its planner): a sweep over no parameter."""
    return sweep([scenario], list(planners), {}, keep_trajectory=keep_trajectory)


def parse_values(spec: str) -> tuple[str, list[Any]]:
    """'gamma=0.035,0.15' -> ('gamma', [0.035, 0.15]); values read as JSON when they parse."""
    name, values = split_assignment(spec, "NAME=V1,V2,...")
    out = []
    for v in values.split(","):
        v = v.strip()
        if not v:
            raise ValueError(f"--param {spec!r}: empty value")
        out.append(json_or_text(v))
    return name, out


def sweep_tasks(scenario: Scenario, planner: str, grid: dict[str, list[Any]]) -> list[Task]:
    """The cartesian product of the parameter values, in a fixed order (`run.sweep`:
    raises SweepError, a ValueError naming the field, on a value the planner refuses)."""
    return sweep([scenario], [planner], grid)


def parse_seeds(spec: str) -> list[int]:
    """'0..49' (inclusive), '3,5,8' or '7'."""
    spec = spec.strip()
    try:
        if ".." in spec:
            a, b = spec.split("..", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError
            return list(range(lo, hi + 1))
        return [int(s) for s in spec.split(",")]
    except ValueError:
        raise ValueError(
            f"--seeds {spec!r}: expected A..B, a list A,B,C or one seed") from None


# -- statistics --------------------------------------------------------------------------
def mean_ci(values: list[float], level: float = 0.95) -> tuple[float, float, float] | None:
    """Mean and the Student-t confidence interval of the mean, or None if empty."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if a.size == 0:
        return None
    m = float(a.mean())
    if a.size == 1:
        return m, m, m
    from scipy import stats

    half = float(stats.t.ppf(0.5 + level / 2, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size))
    return m, m - half, m + half


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float, float]:
    """A proportion and its Wilson score interval (95 % by default)."""
    if n == 0:
        return math.nan, math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return p, max(0.0, c - half), min(1.0, c + half)


def summarise_rows(rows: list[dict[str, Any]], by: str = "planner") -> list[dict[str, Any]]:
    """Per planner: success and collision rates (Wilson), and clearance, length and time
    over the successful runs (reached without a collision; the one rule for unfinished
    runs, `stats.successful`: a run that collided, stalled or timed out counts only in
    the rates, its partial clearance is not averaged)."""
    from planner.studies.stats import successful

    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r[by], []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if successful(r)]
        out.append({
            by: key, "runs": len(rs),
            "success": wilson(len(ok), len(rs)),
            "collisions": wilson(sum(bool(r["collided"]) for r in rs), len(rs)),
            "min_clearance": mean_ci([r["min_clearance"] for r in ok]),
            "path_length": mean_ci([r["path_length"] for r in ok]),
            "travel_time": mean_ci([r["travel_time"] for r in ok]),
        })
    return out


def fmt_ci(v: tuple[float, float, float] | None, digits: int = 2, pct: bool = False) -> str:
    if v is None or not math.isfinite(v[0]):
        return "-"
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    return f"{v[0] * k:.{digits}f} [{v[1] * k:.{digits}f}, {v[2] * k:.{digits}f}]{unit}"


def summary_markdown(summary: list[dict[str, Any]], by: str = "planner") -> str:
    head = f"| {by} | runs | success | collisions | min clearance (m) | path length (m) |" \
           " travel time (s) |"
    lines = [head, "|" + " --- |" * 7]
    for s in summary:
        lines.append(
            f"| {s[by]} | {s['runs']} | {fmt_ci(s['success'], 0, pct=True)} | "
            f"{fmt_ci(s['collisions'], 0, pct=True)} | {fmt_ci(s['min_clearance'])} | "
            f"{fmt_ci(s['path_length'], 1)} | {fmt_ci(s['travel_time'], 1)} |")
    return "\n".join(lines)


# -- tables and files --------------------------------------------------------------------
def _cell(v: Any) -> str:
    if isinstance(v, dict):
        return "/".join(f"{b}" for b in v.values()) if v else "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    return "-" if v is None else str(v)


def table_rows(rows: list[dict[str, Any]], first: list[str]) -> tuple[list[str], list[list[str]]]:
    cols = first + [c for c in METRIC_COLUMNS if c not in first]
    return cols, [[_cell(r.get(c)) for c in cols] for r in rows]


def print_table(rows: list[dict[str, Any]], first: list[str], out) -> None:
    cols, body = table_rows(rows, first)
    head = [c if c != "step_time_ms" else "step_ms(med/p95/max)" for c in cols]
    w = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(head)), file=out)
    for b in body:
        print("  ".join(v.ljust(w[i]) for i, v in enumerate(b)), file=out)


def flat(row: dict[str, Any]) -> dict[str, Any]:
    """A result row flattened for CSV (nested dicts become name.key columns)."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if k == "trajectory":
            continue
        if isinstance(v, dict):
            for a, b in v.items():
                out[f"{k}.{a}"] = b
        else:
            out[k] = v
    return out


def write_rows(rows: list[dict[str, Any]], out: Path, stem: str) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    js = out / f"{stem}.json"
    js.write_text(json.dumps([{k: v for k, v in r.items() if k != "trajectory"}
                              for r in rows], indent=2) + "\n")
    flats = [flat(r) for r in rows]
    cols: list[str] = []
    for f in flats:
        cols += [c for c in f if c not in cols]
    cs = out / f"{stem}.csv"
    with cs.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for f in flats:
            w.writerow(f)
    return cs, js
