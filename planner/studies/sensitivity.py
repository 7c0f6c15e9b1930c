"""The sensitivity matrix of `auv-sandbox reproduce`: the paper's orderings re-measured
with the baselines' open parameters and the MPC's numerical choices swept, on
generated worlds (paired over seeds) and on the bundled scenarios (single runs).

A `Sweep` names one parameter, its values and the planners whose runs it changes; the
other planner of an ordering keeps its defaults on the same world. Every run is a
`planner.studies.compare.Task`; identical tasks (a sweep's default value is the base run) are
run once and shared.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.contract.scenario import Scenario, dumps_scenario, parse_scenario
from planner.studies import compare as C

MPCS = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc")
CELL = "cell"  # a value meaning "one cell of the world's grid", in metres
STALL_S = 60.0
"""The study's progress bound (`RunTask.stall_s`, docs/results.md `stalled`): a run whose
T_C at the pose has not fallen for 60 s of simulated time ends as not reached."""


@dataclass(frozen=True)
class Sweep:
    name: str
    values: tuple[Any, ...]
    planners: tuple[str, ...]  # runs of these planners take the value; others keep defaults
    unit: str = ""
    scenario_field: bool = False  # True: map.resolution of the scenario, not a planner param
    param: str = ""  # the planner parameter, when it differs from `name`
    joint: bool = False  # an ordering is measured only if the sweep changes both sides

    def covers(self, a: str, b: str) -> bool:
        """Whether the ordering a vs b is measured along this sweep on generated worlds."""
        if self.joint or self.scenario_field:
            return a in self.planners and b in self.planners
        return a in self.planners or b in self.planners

    @property
    def key(self) -> str:
        return self.param or self.name

    def resolve(self, value: Any, resolution: float) -> Any:
        return resolution if value == CELL else value

    def label(self, value: Any, resolution: float) -> str:
        if value == CELL:
            return f"1 cell ({resolution:g}{self.unit})"
        return f"{value:g}{self.unit}" if isinstance(value, float | int) else str(value)


def default_sweeps() -> tuple[Sweep, ...]:
    """The issue's matrix: APF rho0, DC tile, gamma, MPC dt, grid resolution."""
    return (
        Sweep("rho0", (CELL, 1.0, 2.5), ("mpc-apfcbf",), " m"),
        Sweep("tile", (CELL, 2.0, 4.0), ("mpc-dc",), " m"),
        Sweep("gamma", (0.035, 0.15, 0.35), MPCS, joint=True),
        Sweep("dt", (0.05, 0.1, 0.2), ("mpc-fmcbf", "mpc-apfcbf"), " s", joint=True),
        Sweep("resolution", (0.25, 0.5, 1.0), ("mpc-fmcbf", "mpc-apfcbf", "astar", "fmm"),
              " m", scenario_field=True),
    )


GAMMA_MATCH = Sweep("gamma-match", (0.035, 0.07, 0.15, 0.35), ("mpc-apfcbf",), param="gamma")
"""APF's gamma grid for the gamma at which it matches FMCBF's default clearance."""
MOVING_PREDICTION = Sweep("moving_prediction", ("static", "translate"), MPCS)


def planner_defaults(planner: str) -> dict[str, Any]:
    """The planner's documented parameter defaults (what an empty override means)."""
    import dataclasses

    from planner.planners.base import planner_class

    cls = planner_class(planner).Params
    return {f.name: f.default for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING}


def supports(planner: str, param: str) -> bool:
    return param in planner_defaults(planner)


def with_resolution(sc: Scenario, resolution: float) -> Scenario:
    d = json.loads(dumps_scenario(sc))
    d["map"]["resolution"] = resolution
    return parse_scenario(d)


def with_fields(sc: Scenario, **sections: dict[str, Any]) -> Scenario:
    """The scenario with some fields of its top-level sections replaced."""
    d = json.loads(dumps_scenario(sc))
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return parse_scenario(d)


@dataclass
class Matrix:
    """Tasks keyed by what they run; `add` returns the key, rows come back by key."""

    tasks: dict[tuple, C.Task] = field(default_factory=dict)
    rows: dict[tuple, dict[str, Any]] = field(default_factory=dict)

    def add(self, world: str, scenario_json: str, planner: str, params: dict[str, Any],
            labels: dict[str, Any], keep_trajectory: bool = False) -> tuple:
        key = (world, planner, json.dumps(params, sort_keys=True))
        if key not in self.tasks:
            self.tasks[key] = C.Task(scenario_json, planner, dict(params), dict(labels),
                                     keep_trajectory, stall_s=STALL_S)
        return key

    def run(self, runner: Callable[[list[C.Task]], list[dict[str, Any]]]) -> None:
        """Run the tasks without a row, longest first (`expected_cost`), so the pool's
        tail is short runs; batches of at most MAX_RUNS dealt round-robin, so each
        batch is longest-first too."""
        for chunk in self.order():
            for k, r in zip(chunk, runner([self.tasks[k] for k in chunk]), strict=True):
                self.rows[k] = r

    def order(self) -> list[list[tuple]]:
        """The batches `run` submits, each in the order the pool takes them."""
        todo = sorted((k for k in self.tasks if k not in self.rows),
                      key=lambda k: -expected_cost(self.tasks[k]))
        n = math.ceil(len(todo) / C.MAX_RUNS)
        return [todo[i::n] for i in range(n)]

    def __getitem__(self, key: tuple) -> dict[str, Any]:
        return self.rows[key]


def expected_cost(task: C.Task) -> float:
    """A rough rank of a run's CPU cost, to start the long runs first: the planner steps
    to cover the straight start-goal distance at 1 m/s, each costing one unit plus the
    grid's nodes per 10,000 (a field update's march), three times that with local
    sensing (rebuilds as the sonar reveals), and Q-learning's training as 20 units a
    step. Only the order of runs depends on it, never a row."""
    d = json.loads(task.scenario_json)
    mp, a, b = d["map"], d["start"], d["goal"]
    nodes = (mp["width"] / mp["resolution"] + 1) * (mp["height"] / mp["resolution"] + 1)
    dt = float(task.params.get("dt", d.get("planner", {}).get("params", {}).get("dt", 0.1)))
    steps = math.hypot(b["x"] - a["x"], b["y"] - a["y"]) / dt
    local = d.get("sensing", {}).get("mode", "global") == "local"
    per_step = 1.0 + nodes / 1e4 * (3.0 if local else 1.0)
    if (task.planner or d.get("planner", {}).get("name")) == "qlearning":
        per_step *= 20.0
    return steps * per_step


def _override(planner: str, sweep: Sweep, value: Any, base: dict[str, Any],
              every_mpc: bool = False, cell: bool = False) -> dict[str, Any]:
    """Planner params of one run: a sweep's value for the planners it varies (with
    `every_mpc`, a joint sweep varies all MPC planners), the empty override for its
    default."""
    params = dict(base)
    varied = planner in sweep.planners or (every_mpc and sweep.joint and planner in MPCS)
    if sweep.scenario_field or not varied:
        return params
    default = planner_defaults(planner).get(sweep.key)
    if value == default or (cell and default is None):
        return params  # the default (None for rho0 means one cell)
    params[sweep.key] = value
    return params


def _generate_one(args: tuple) -> Scenario:
    generate, kind, seed, options = args
    return generate(kind, seed, **options)


def generate_all(generate: Callable[..., Scenario], jobs: Sequence[tuple[str, int]],
                 options: dict[str, Any], workers: int = 1) -> list[Scenario]:
    """The generated worlds of (kind, seed) pairs, on a process pool when workers > 1."""
    args = [(generate, k, s, options) for k, s in jobs]
    if workers <= 1 or len(args) < 2:
        return [_generate_one(a) for a in args]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(workers, C.MAX_WORKERS)) as pool:
        return list(pool.map(_generate_one, args, chunksize=4))


@dataclass
class GeneratedStudy:
    """Sweeps over generated worlds of several kinds, keyed for paired comparisons."""

    kinds: Sequence[str]
    seeds: Sequence[int]
    sweeps: Sequence[Sweep]
    base_planners: Sequence[str] = MPCS
    gen_options: dict[str, Any] = field(default_factory=dict)
    keys: dict[tuple, tuple] = field(default_factory=dict)  # (kind, sweep, value, planner,
    # seed) -> matrix key; sweep "base" for the default runs

    def build(self, m: Matrix, generate: Callable[..., Scenario], workers: int = 1) -> None:
        jobs = [(kind, seed) for kind in self.kinds for seed in self.seeds]
        worlds_of = dict(zip(jobs, generate_all(generate, jobs, self.gen_options, workers),
                             strict=True))
        for kind in self.kinds:
            for seed in self.seeds:
                base = worlds_of[(kind, seed)]
                res0 = base.map.resolution
                worlds = {res0: dumps_scenario(base)}
                for p in self.base_planners:
                    self.keys[(kind, "base", None, p, seed)] = m.add(
                        f"{kind}/{seed}/{res0}", worlds[res0], p, {},
                        {"kind": kind, "seed": seed})
                for sw in self.sweeps:
                    for v in sw.values:
                        val = sw.resolve(v, res0)
                        res = val if sw.scenario_field else res0
                        if res not in worlds:  # the same world on another grid
                            worlds[res] = dumps_scenario(with_resolution(base, res))
                        for p in self.base_planners:
                            if (sw.joint or sw.scenario_field) and p not in sw.planners:
                                continue  # no ordering along this sweep needs the run
                            params = _override(p, sw, val, {}, cell=v == CELL)
                            self.keys[(kind, sw.name, v, p, seed)] = m.add(
                                f"{kind}/{seed}/{res}", worlds[res], p, params,
                                {"kind": kind, "seed": seed})

    def rows(self, m: Matrix, kind: str, sweep: str, value: Any, planner: str
             ) -> list[dict[str, Any]]:
        return [m[self.keys[(kind, sweep, value, planner, s)]] for s in self.seeds
                if (kind, sweep, value, planner, s) in self.keys]


@dataclass
class ScenarioStudy:
    """The same sweeps on one bundled scenario (one run per setting)."""

    name: str
    scenario: Scenario
    planners: Sequence[str]
    sweeps: Sequence[Sweep]
    keep_trajectory: bool = True
    needed: Sequence[str] = ()  # planners some ordering compares (default: all); only
    # these are re-run along the sweeps
    keys: dict[tuple, tuple] = field(default_factory=dict)  # (sweep, value, planner) -> key

    def build(self, m: Matrix) -> None:
        res0 = self.scenario.map.resolution
        worlds = {res0: dumps_scenario(self.scenario)}
        for p in self.planners:
            self.keys[("base", None, p)] = m.add(f"{self.name}/{res0}", worlds[res0], p, {},
                                                 {"scenario_key": self.name},
                                                 self.keep_trajectory)
        for sw in self.sweeps:
            for v in sw.values:
                val = sw.resolve(v, res0)
                res = val if sw.scenario_field else res0
                if res not in worlds:
                    worlds[res] = dumps_scenario(with_resolution(self.scenario, res))
                for p in self.needed or self.planners:
                    if not (sw.scenario_field or p in sw.planners or p in MPCS):
                        # a geometric planner has no MPC parameters: its base run stands
                        self.keys[(sw.name, v, p)] = self.keys[("base", None, p)]
                        continue
                    self.keys[(sw.name, v, p)] = m.add(
                        f"{self.name}/{res}", worlds[res], p,
                        _override(p, sw, val, {}, every_mpc=True, cell=v == CELL),
                        {"scenario_key": self.name})

    def row(self, m: Matrix, sweep: str, value: Any, planner: str) -> dict[str, Any] | None:
        k = self.keys.get((sweep, value, planner))
        return None if k is None else m[k]


def sweeps_for(planners: Sequence[str], sweeps: Sequence[Sweep]) -> list[Sweep]:
    """The sweeps that change at least one of these planners (and that the planners
    support: a parameter not in this build is left out rather than faked)."""
    out = []
    for sw in sweeps:
        if sw.scenario_field:
            out.append(sw)
            continue
        varied = [p for p in sw.planners if p in planners]
        if varied and all(supports(p, sw.key) for p in varied):
            out.append(sw)
    return out
