"""Comparison runs: several planners on one scenario, parameter sweeps and seeded
batches over generated worlds, run in a process pool (method page, section 5).

Every run is independent and seeded by its scenario, so a batch gives the same numbers
in any order and on any number of workers: results are keyed by the task's index and
returned in task order. Only the wall-clock fields (`step_time_ms`, `wall_time_s`,
`realtime_factor`, planning times) differ between repeats.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.scenario import Scenario, dumps_scenario, loads_scenario

COMPARISON_PLANNERS = ("astar", "fmm", "qlearning", "mpc-apfcbf", "mpc-dc", "mpc-fmcbf")
MAX_RUNS = 2000  # a sweep larger than this is refused
MAX_WORKERS = 8
WALL_LIMIT_S = 600.0  # a single run stops (status "wall-timeout") after this long
TIMING_KEYS = ("step_time_ms", "wall_time_s", "realtime_factor", "plan_ms_total", "train_s",
               "field_update_ms")
METRIC_COLUMNS = ("planner", "status", "reached", "collided", "min_clearance", "path_length",
                  "travel_time", "steps", "infeasible_steps", "step_time_ms", "field_updates",
                  "wall_time_s")


@dataclass(frozen=True)
class Task:
    """One run: a scenario (as its JSON text, so it pickles cheaply), a planner and
    parameter overrides, plus labels that end up in the result row."""

    scenario_json: str
    planner: str
    params: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, Any] = field(default_factory=dict)
    keep_trajectory: bool = False
    wall_limit_s: float = WALL_LIMIT_S


def run_task(task: Task) -> dict[str, Any]:
    """Run one task to the end (or to its wall limit) and return its result row."""
    from planner.sim import Simulation

    scenario = loads_scenario(task.scenario_json)
    t0 = time.perf_counter()
    sim = Simulation(scenario, task.planner, dict(task.params))
    for _ in sim.steps():
        if time.perf_counter() - t0 > task.wall_limit_s:
            break
    res = sim.result(time.perf_counter() - t0)
    row: dict[str, Any] = {**task.labels, "scenario": scenario.name, **res.metrics.to_dict()}
    if sim.status == "running":
        row["status"] = "wall-timeout"
    stats = getattr(sim.planner, "stats", None)
    if callable(stats):
        row["planner_stats"] = stats()
    if task.keep_trajectory:
        tr = res.trajectory
        row["trajectory"] = {"x": tr.x, "y": tr.y, "t": tr.t}
    return row


def run_tasks(tasks: list[Task], workers: int = 1,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run tasks on `workers` processes (1: in this process); rows in task order."""
    if len(tasks) > MAX_RUNS:
        raise ValueError(f"{len(tasks)} runs exceed the cap of {MAX_RUNS}")
    workers = max(1, min(int(workers), MAX_WORKERS, len(tasks) or 1))
    out: list[dict[str, Any] | None] = [None] * len(tasks)
    done = 0
    if workers == 1:
        for i, t in enumerate(tasks):
            out[i] = run_task(t)
            done += 1
            if progress:
                progress(done, len(tasks))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futs = {pool.submit(run_task, t): i for i, t in enumerate(tasks)}
            for f in as_completed(futs):
                out[futs[f]] = f.result()
                done += 1
                if progress:
                    progress(done, len(tasks))
    return [r for r in out if r is not None]


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 2))


def deterministic(row: dict[str, Any]) -> dict[str, Any]:
    """A result row without its wall-clock fields (what must match between repeats)."""
    out = {k: v for k, v in row.items() if k not in TIMING_KEYS}
    if isinstance(out.get("planner_stats"), dict):
        out["planner_stats"] = {k: v for k, v in out["planner_stats"].items()
                                if k not in TIMING_KEYS}
    return out


# -- tasks -------------------------------------------------------------------------------
def compare_tasks(scenario: Scenario, planners: Iterable[str], keep_trajectory: bool = False
                  ) -> list[Task]:
    text = dumps_scenario(scenario)
    return [Task(text, p, {}, {}, keep_trajectory) for p in planners]


def parse_values(spec: str) -> tuple[str, list[Any]]:
    """'gamma=0.035,0.15' -> ('gamma', [0.035, 0.15]); values read as JSON when they parse."""
    if "=" not in spec:
        raise ValueError(f"--param {spec!r}: expected NAME=V1,V2,...")
    name, values = spec.split("=", 1)
    name = name.strip()
    if not name:
        raise ValueError(f"--param {spec!r}: empty parameter name")
    out = []
    for v in values.split(","):
        v = v.strip()
        if not v:
            raise ValueError(f"--param {spec!r}: empty value")
        try:
            out.append(json.loads(v))
        except json.JSONDecodeError:
            out.append(v)
    return name, out


def sweep_tasks(scenario: Scenario, planner: str, grid: dict[str, list[Any]]) -> list[Task]:
    """The cartesian product of the parameter values, in a fixed order."""
    text = dumps_scenario(scenario)
    names = list(grid)
    tasks = []
    for combo in itertools.product(*(grid[n] for n in names)):
        params = dict(zip(names, combo, strict=True))
        tasks.append(Task(text, planner, params, dict(params)))
    return tasks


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
    """Per planner: success and collision rates (Wilson), clearance over all runs (0 for
    a collision, as the contract defines), length and time over successful runs."""
    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r[by], []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if r["reached"] and not r["collided"]]
        out.append({
            by: key, "runs": len(rs),
            "success": wilson(len(ok), len(rs)),
            "collisions": wilson(sum(bool(r["collided"]) for r in rs), len(rs)),
            "min_clearance": mean_ci([r["min_clearance"] for r in rs]),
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
