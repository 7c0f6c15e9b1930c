"""One run to the end, the one sweep expander and the one process pool.

Every face runs a task through `run_to_end`: `auv-sandbox run`, `compare` and `sweep`,
the REST job worker (`server/jobs/worker.py`, on the local pool or on Dask) and the reproduction
study. So a run gives the same row everywhere (docs/results.md):

    {**labels, "scenario", "seed", "planner", "params", **Metrics.to_dict(),
     "planner_stats"?, "trajectory"?}

`status` (from `Metrics`) is `reached`, `collided`, `timeout` (simulated `max_time`
spent), `wall-timeout` (the task's wall-clock limit), `step-limit` (the bound on planner
steps that `max_time` implies, a guard against a planner that does not advance time),
`stalled` (the task's progress bound `stall_s`: `StallWatch`) or `cancelled`
(`should_stop` answered true). Only the wall-clock keys (`TIMING_KEYS`)
differ between repeats of a task.
"""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import logging
import math
import multiprocessing as mp
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from planner.contract.path import is_scenario_path, set_scenario_path
from planner.contract.scenario import (
    Scenario,
    ScenarioError,
    dumps_scenario,
    loads_scenario,
    parse_scenario,
)
from planner.planners.base import HasStats, ParamError, param_names, parse_params, planner_class
from planner.sim.bounds import MAX_RUNS, MAX_WORKERS, WALL_LIMIT_S, default_workers  # noqa: F401
from planner.sim.lifeline import watch_parent  # the pools' initializer (light: stdlib only)

if TYPE_CHECKING:  # a type only; planner.sim.simulation imports nothing from here
    from planner.sim.simulation import Simulation, StepRecord

log = logging.getLogger("planner")

TIMING_KEYS = ("step_time_ms", "wall_time_s", "realtime_factor", "plan_ms_total", "train_s",
               "field_update_ms")


@dataclass(frozen=True)
class RunTask:
    """One run: a scenario (as its JSON text, so it pickles cheaply), a planner (None:
    the scenario's own) and parameter overrides on top of the scenario's, plus labels
    that lead the result row (a sweep's swept values)."""

    scenario_json: str
    planner: str | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    labels: Mapping[str, Any] = field(default_factory=dict)
    keep_trajectory: bool = False
    wall_limit_s: float = WALL_LIMIT_S
    stall_s: float | None = None  # the progress bound (StallWatch); None: none


STALL_PROGRESS_S = 1.0
"""The least fall of T_C at the pose (s) that counts as progress toward the goal."""


class StallWatch:
    """The progress bound: a run stalls when T_C at the pose (the planner's `t_c`, the
    arrival time to the goal) has not fallen by `STALL_PROGRESS_S` below its best for
    `stall_s` seconds of simulated time. A field update that raises T_C above the best
    (the sonar revealed a wall: the goal is farther than it looked) starts a new
    reference and restarts the clock. Steps without a finite `t_c` (a path planner) are
    not watched."""

    def __init__(self, stall_s: float):
        if not stall_s > 0:
            raise ValueError(f"stall_s: must be > 0, got {stall_s!r}")
        self.stall_s = float(stall_s)
        self.best: float | None = None
        self.since = 0.0

    def stalled(self, t: float, t_c: float, field_updated: bool) -> bool:
        """Feed one step (its start time, t_c, whether its fields were rebuilt); true
        once the run has made no progress for `stall_s`."""
        if not math.isfinite(t_c):
            return False
        if (self.best is None or t_c <= self.best - STALL_PROGRESS_S
                or (field_updated and t_c > self.best)):
            self.best, self.since = t_c, t
            return False
        return t - self.since >= self.stall_s


Progress = Callable[["Simulation", "StepRecord"], None]


def open_run(task: RunTask) -> Simulation:
    """The task's simulation before its first step. Raises ScenarioError or ParamError."""
    sc = loads_scenario(task.scenario_json)
    if sc.is_3d:  # (imported only for a 3D world: numba loads with it)
        from planner.sim.simulation3d import Simulation3D

        return Simulation3D(sc, task.planner, dict(task.params))
    from planner.sim.simulation import Simulation

    return Simulation(sc, task.planner, dict(task.params))


def run_to_end(task: RunTask, progress: Progress | None = None,
               should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Run a task until it ends, at its wall limit, its step bound, or when
    `should_stop()` is true (polled every planner step): `Simulation.run`, the one run
    loop. `progress(sim, record)` is called after every step. Returns the row."""
    return finish(open_run(task), task, progress, should_stop)


def finish(sim: Simulation, task: RunTask, progress: Progress | None = None,
           should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """`run_to_end` on a simulation already opened with `open_run(task)` (for callers
    that also want the simulation itself, e.g. to draw it)."""
    watch = None if task.stall_s is None else StallWatch(task.stall_s)

    def step_done(rec: StepRecord) -> None:
        if progress is not None:
            progress(sim, rec)
        if watch is not None and watch.stalled(rec.t, rec.decision.t_c,
                                               rec.decision.field_updated):
            sim.stop("stalled")

    res = sim.run(step_done, should_stop, task.wall_limit_s)
    sc = sim.scenario
    row: dict[str, Any] = {**task.labels, "scenario": sc.name, "seed": sc.simulation.seed,
                           "planner": sim.planner_name, "params": dict(task.params),
                           **res.metrics.to_dict()}
    if isinstance(sim.planner, HasStats):
        row["planner_stats"] = sim.planner.stats()
    if task.keep_trajectory:
        row["trajectory"] = res.trajectory.to_dict()
    return clean(row)


def clean(value: Any) -> Any:
    """JSON-safe copy: NaN and infinities become None, tuples lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


def deterministic(row: dict[str, Any]) -> dict[str, Any]:
    """A result row without its wall-clock fields (what must match between repeats)."""
    out = {k: v for k, v in row.items() if k not in TIMING_KEYS}
    if isinstance(out.get("planner_stats"), dict):
        out["planner_stats"] = {k: v for k, v in out["planner_stats"].items()
                                if k not in TIMING_KEYS}
    return out


# -- the sweep expander ------------------------------------------------------------------
class SweepError(ValueError):
    """A sweep that cannot run; `errors` are (field, message) pairs naming the request's
    fields (`planners[1]`, `sweep.gamma`), `runs` is set when it is only too large."""

    def __init__(self, errors: list[tuple[str, str]], runs: int | None = None):
        self.errors = errors
        self.runs = runs
        super().__init__("; ".join(f"{f}: {m}" for f, m in errors))


def sweep(worlds: Sequence[Scenario], planners: Sequence[str] | None,
          grid: Mapping[str, Sequence[Any]], *, keep_trajectory: bool = False,
          max_runs: int = MAX_RUNS, wall_limit_s: float = WALL_LIMIT_S) -> list[RunTask]:
    """The runs of a sweep, in a fixed order: for each planner (default: the first
    world's), each combination of the swept values it has a parameter for (cartesian
    product, in the grid's order), each world. Each planner sweeps only the parameters
    it has, so one sweep can compare planners; a swept name no planner has, an unknown
    planner, a value a planner refuses and more than `max_runs` runs raise SweepError,
    before anything runs. A run's labels are its swept values."""
    if not worlds:
        raise SweepError([("scenario", "no world to run")])
    # keys with a dot are scenario paths ('environment.current.velocity'): each value
    # is a variant of every world (set_scenario_path), labelled with the value
    variants = _scenario_variants(worlds, {k: v for k, v in grid.items()
                                           if is_scenario_path(k)})
    grid = {k: v for k, v in grid.items() if not is_scenario_path(k)}
    planners = list(planners or [worlds[0].planner.name])
    errors: list[tuple[str, str]] = []
    axes: dict[str, list[str]] = {}
    for i, name in enumerate(planners):
        try:
            known = param_names(name)
        except ParamError as exc:
            errors.append((f"planners[{i}]", str(exc).removeprefix("planner.name: ")))
            continue
        axes[name] = [k for k in grid if k in known]
    if not errors:  # only with every planner known can a name be said to fit none
        errors += [(f"sweep.{key}", f"no planner in {planners} has a parameter '{key}'")
                   for key in grid if not any(key in keys for keys in axes.values())]
    if errors:
        raise SweepError(errors)
    n = sum(math.prod(len(grid[k]) for k in keys) for keys in axes.values()) * len(variants)
    if n > max_runs:
        raise SweepError([("sweep", f"{n} runs, more than the cap of {max_runs}")], runs=n)
    worlds = [w for _, w in variants]
    texts = [(labels, dumps_scenario(w)) for labels, w in variants]
    tasks = []
    for name in planners:
        keys = axes[name]
        cls = planner_class(name)
        for combo in itertools.product(*(grid[k] for k in keys)):
            params = dict(zip(keys, combo, strict=True))
            for w in worlds:  # the base parameters are each world's own for its planner
                base = dict(w.planner.params) if name == w.planner.name else {}
                try:
                    parse_params(cls.Params, {**base, **params}, name)
                except ParamError as exc:
                    errors.append(_param_field(str(exc), grid, name))
                    break
            else:
                tasks += [RunTask(t, name, params, {**labels, **params}, keep_trajectory,
                                  wall_limit_s) for labels, t in texts]
    if errors:
        raise SweepError(list(dict.fromkeys(errors)))
    return tasks


def _scenario_variants(worlds: Sequence[Scenario], paths: Mapping[str, Sequence[Any]]
                       ) -> list[tuple[dict[str, Any], Scenario]]:
    """Each world under each combination of scenario-path values, validated; labels are
    the path values. Raises SweepError naming `sweep.<path>` for a value it refuses."""
    if not paths:
        return [({}, w) for w in worlds]
    keys = list(paths)
    n = math.prod(len(paths[k]) for k in keys) * len(worlds)
    if n > MAX_RUNS:
        raise SweepError([("sweep", f"{n} worlds, more than the cap of {MAX_RUNS}")], runs=n)
    out, errors = [], []
    for combo in itertools.product(*(paths[k] for k in keys)):
        labels = dict(zip(keys, combo, strict=True))
        for w in worlds:
            data = w.model_dump(mode="json")  # a fresh copy: the paths are set in it
            try:
                for k, v in labels.items():
                    set_scenario_path(data, k, v)
                out.append((labels, parse_scenario(data)))
            except ScenarioError as exc:
                errors += [(f"sweep.{k}", f"{v!r}: {'; '.join(exc.errors)}")
                           for k, v in labels.items()][:1]
            except ValueError as exc:
                errors.append((f"sweep.{str(exc).partition(':')[0]}", str(exc)))
    if errors:
        raise SweepError(list(dict.fromkeys(errors)))
    return out


def _param_field(msg: str, grid: Mapping[str, Any], planner: str) -> tuple[str, str]:
    head, _, text = msg.partition(": ")
    name = head.removeprefix("planner.params.")
    if name in grid:
        return f"sweep.{name}", f"{text} (planner {planner})"
    return head, text


def with_seeds(world: Scenario, seeds: Sequence[int]) -> list[Scenario]:
    """The world once per seed (`simulation.seed`), in order."""
    out = []
    for seed in seeds:
        data = world.model_dump(mode="json")
        data["simulation"]["seed"] = int(seed)
        out.append(parse_scenario(data))
    return out


# -- the process pool --------------------------------------------------------------------
class _TrackingContext:
    """A multiprocessing context that keeps every process it starts: the pool's
    workers, which the executor starts through the context it is given (its public
    `mp_context`), so the pool can list and kill them without the executor's private
    state. Everything else is the wrapped context's."""

    def __init__(self, ctx: Any):
        self._ctx = ctx
        self.started: list = []

    def Process(self, *args: Any, **kwargs: Any) -> Any:  # the context's own name
        proc = self._ctx.Process(*args, **kwargs)
        self.started.append(proc)
        return proc

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctx, name)


class WorkerPool:
    """`workers` spawned processes (so no state leaks in from the parent) that run
    `submit(fn, arg)` calls; a pool broken by a dead worker is replaced on the next
    submit, and `abort()` stops every call at once (a process cannot be told to stop one)."""

    def __init__(self, workers: int, initializer: Callable[[], None] | None = watch_parent):
        self.workers = max(1, int(workers))
        self._initializer = initializer
        self._lock = threading.Lock()
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        self._context = _TrackingContext(mp.get_context("spawn"))
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self._context,
                                      initializer=self._initializer)

    def capacity(self) -> int:
        return self.workers

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> cf.Future:
        with self._lock:
            try:
                return self._pool.submit(fn, arg)
            except cf.process.BrokenProcessPool:
                log.warning("worker pool was broken (a worker died); starting a new one")
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                return self._pool.submit(fn, arg)

    def _processes(self) -> list:
        """The current pool's started workers that are still running."""
        self._context.started = [p for p in self._context.started
                                 if p.pid is None or p.is_alive()]  # None: not yet started
        return [p for p in self._context.started if p.pid is not None]

    def pids(self) -> list[int]:
        return [p.pid for p in self._processes()]

    def abort(self) -> None:
        """Kill every worker and start a fresh pool; calls in flight fail."""
        with self._lock:
            for p in self._processes():
                p.kill()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()

    def close(self) -> None:
        with self._lock:
            procs = self._processes()
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.kill()
            for p in procs:
                p.join(timeout=5)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_tasks(tasks: Sequence[RunTask], workers: int = 1,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run tasks on `workers` processes (1: in this process); rows in task order.
    `progress(done, total)` is called as each run ends."""
    if len(tasks) > MAX_RUNS:
        raise ValueError(f"{len(tasks)} runs exceed the cap of {MAX_RUNS}")
    workers = max(1, min(int(workers), MAX_WORKERS, len(tasks) or 1))
    out: list[dict[str, Any] | None] = [None] * len(tasks)
    if workers == 1:
        for i, t in enumerate(tasks):
            out[i] = run_to_end(t)
            if progress:
                progress(i + 1, len(tasks))
    else:
        with WorkerPool(workers) as pool:
            futs = {pool.submit(run_to_end, t): i for i, t in enumerate(tasks)}
            for done, f in enumerate(cf.as_completed(futs), 1):
                out[futs[f]] = f.result()
                if progress:
                    progress(done, len(tasks))
    return [r for r in out if r is not None]
