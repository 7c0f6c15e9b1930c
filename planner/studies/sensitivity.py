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
    scenario_path: str = ""  # a scenario field ("map.resolution", "vehicle.radius"), not
    # a planner parameter
    param: str = ""  # the planner parameter, when it differs from `name`
    joint: bool = False  # an ordering is measured only if the sweep changes both sides
    fixed: tuple[tuple[str, Any], ...] = ()  # planner parameters every run of it also takes

    @property
    def scenario_field(self) -> bool:
        return bool(self.scenario_path)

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
    """The sensitivity matrix: APF rho0, DC tile, gamma, MPC dt (with 0.15 s, the step the
    paper's Table 1 implies), grid resolution."""
    return (
        Sweep("rho0", (CELL, 1.0, 2.5), ("mpc-apfcbf",), " m"),
        Sweep("tile", (CELL, 2.0, 4.0), ("mpc-dc",), " m"),
        Sweep("gamma", (0.035, 0.15, 0.35), MPCS, joint=True),
        Sweep("dt", (0.05, 0.1, 0.15, 0.2), ("mpc-fmcbf", "mpc-apfcbf"), " s", joint=True),
        Sweep("resolution", (0.25, 0.5, 1.0), ("mpc-fmcbf", "mpc-apfcbf", "astar", "fmm"),
              " m", scenario_path="map.resolution"),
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


def with_path(sc: Scenario, path: str, value: Any) -> Scenario:
    """The scenario with the field at dotted `path` set (validated: ScenarioError)."""
    from planner.contract.path import apply_scenario_path

    return parse_scenario(apply_scenario_path(json.loads(dumps_scenario(sc)), path, value))


def with_resolution(sc: Scenario, resolution: float) -> Scenario:
    return with_path(sc, "map.resolution", resolution)


def with_fields(sc: Scenario, **sections: dict[str, Any]) -> Scenario:
    """The scenario with some fields of its top-level sections replaced."""
    d = json.loads(dumps_scenario(sc))
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return parse_scenario(d)


def path_supported(sc: Scenario, path: str, value: Any) -> bool:
    """Whether this build's scenario format takes `value` at `path` on this scenario."""
    from planner.contract.scenario import ScenarioError

    try:
        with_path(sc, path, value)
    except (ScenarioError, ValueError, KeyError, TypeError):
        return False
    return True


JITTER_N, JITTER_RADIUS, JITTER_DEG, JITTER_SEED = 20, 0.5, 5.0, 19
"""A bundled scenario's jittered starts: 20 start poses within 0.5 m and 5 degrees of
its own, drawn from numpy's default_rng([19, k]) for start k."""


def jittered_starts(sc: Scenario, n: int = JITTER_N, radius: float = JITTER_RADIUS,
                    degrees: float = JITTER_DEG, seed: int = JITTER_SEED,
                    attempts: int = 100) -> list[Scenario]:
    """`n` copies of the scenario, start k moved uniformly over the disc of `radius`
    metres and turned uniformly within +-`degrees`, drawn from default_rng([seed, k]):
    the same starts on every machine and for every planner (paired by k). A draw whose
    start lies closer than `radius` to an obstacle (the hull included) is drawn again,
    at most `attempts` times (ValueError then)."""
    import numpy as np
    import shapely

    from planner.world.geometry import moving_obstacles, static_union

    geom, movers = static_union(sc), moving_obstacles(sc)
    keep = radius + sc.vehicle.radius
    s = sc.start
    out = []
    for k in range(n):
        rng = np.random.default_rng([seed, k])
        for _ in range(attempts):
            rho, ang, turn = (float(v) for v in rng.random(3))
            x = s.x + radius * math.sqrt(rho) * math.cos(2 * math.pi * ang)
            y = s.y + radius * math.sqrt(rho) * math.sin(2 * math.pi * ang)
            if not (0 <= x <= sc.map.width and 0 <= y <= sc.map.height):
                continue
            near = (not geom.empty and (geom.inside(x, y)
                                        or shapely.distance(geom.union, shapely.Point(x, y))
                                        < keep)) \
                or any(m.signed_distance(x, y, 0.0) < keep for m in movers)
            if near:
                continue
            heading = s.heading + math.radians(degrees) * (2 * turn - 1)
            start = {"x": round(x, 6), "y": round(y, 6), "heading": round(heading, 6)}
            out.append(with_fields(sc, start=start))
            break
        else:
            raise ValueError(f"{sc.name}: no start within {radius} m of ({s.x}, {s.y}) keeps "
                             f"{keep} m from the obstacles in {attempts} draws")
    return out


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
    if not varied:
        return params
    defaults = planner_defaults(planner)
    params.update({k: v for k, v in sweep.fixed if defaults.get(k, object()) != v})
    if sweep.scenario_field:
        return params
    default = defaults.get(sweep.key)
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


class Worlds:
    """A base world and its variants along scenario-field sweeps, each made once: the
    matrix tag and the scenario text, or None when the value is refused on this world
    (a hull that overlaps the start: that run is not made)."""

    def __init__(self, prefix: str, base: Scenario):
        self.prefix, self.base = prefix, base
        self.res0 = base.map.resolution
        self._text: dict[tuple[str, Any], str | None] = {("", None): dumps_scenario(base)}

    def base_tag(self) -> str:
        return f"{self.prefix}/{self.res0}"

    def get(self, sw: Sweep | None, value: Any) -> tuple[str, str] | None:
        if sw is None or not sw.scenario_field:
            return self.base_tag(), self._text[("", None)]
        key = (sw.scenario_path, value)
        if key not in self._text:
            from planner.contract.scenario import ScenarioError

            try:
                self._text[key] = dumps_scenario(with_path(self.base, *key))
            except (ScenarioError, ValueError):
                self._text[key] = None
        text = self._text[key]
        if text is None:
            return None
        if sw.scenario_path == "map.resolution":
            return f"{self.prefix}/{value}", text
        return f"{self.prefix}/{self.res0}/{sw.scenario_path}={value}", text


@dataclass
class GeneratedStudy:
    """Sweeps over generated worlds of several kinds, keyed for paired comparisons."""

    kinds: Sequence[str]
    seeds: Sequence[int]
    sweeps: Sequence[Sweep]
    base_planners: Sequence[str] = MPCS
    gen_options: dict[str, Any] = field(default_factory=dict)
    extra_planners: Sequence[str] = ()  # run at their defaults only, on every world
    keys: dict[tuple, tuple] = field(default_factory=dict)  # (kind, sweep, value, planner,
    # seed) -> matrix key; sweep "base" for the default runs
    worlds: dict[tuple[str, int], Scenario] = field(default_factory=dict)

    @property
    def planners(self) -> list[str]:
        return [*self.base_planners, *(p for p in self.extra_planners
                                       if p not in self.base_planners)]

    def build(self, m: Matrix, generate: Callable[..., Scenario] | None = None,
              workers: int = 1) -> None:
        """Add the runs to `m`; the worlds generated here unless given (`worlds`)."""
        jobs = [(kind, seed) for kind in self.kinds for seed in self.seeds]
        if any(j not in self.worlds for j in jobs):
            self.worlds = dict(zip(jobs, generate_all(generate, jobs, self.gen_options,
                                                      workers), strict=True))
        for kind in self.kinds:
            for seed in self.seeds:
                w = Worlds(f"{kind}/{seed}", self.worlds[(kind, seed)])
                labels = {"kind": kind, "seed": seed}
                tag, text = w.get(None, None)
                for p in self.planners:
                    self.keys[(kind, "base", None, p, seed)] = m.add(tag, text, p, {}, labels)
                for sw in self.sweeps:
                    for v in sw.values:
                        val = sw.resolve(v, w.res0)
                        world = w.get(sw, val)
                        if world is None:
                            continue
                        for p in self.base_planners:
                            if (sw.joint or sw.scenario_field) and p not in sw.planners:
                                continue  # no ordering along this sweep needs the run
                            params = _override(p, sw, val, {}, cell=v == CELL)
                            self.keys[(kind, sw.name, v, p, seed)] = m.add(
                                *world, p, params, labels)

    def rows(self, m: Matrix, kind: str, sweep: str, value: Any, planner: str
             ) -> list[dict[str, Any]]:
        return [m[self.keys[(kind, sweep, value, planner, s)]] for s in self.seeds
                if (kind, sweep, value, planner, s) in self.keys]


@dataclass
class ScenarioStudy:
    """The same sweeps on one bundled scenario (one run per setting from its own start),
    and every planner from `jitter` jittered starts (`jittered_starts`, keyed
    ("jitter", k, planner)) for intervals at the defaults."""

    name: str
    scenario: Scenario
    planners: Sequence[str]
    sweeps: Sequence[Sweep]
    keep_trajectory: bool = True
    needed: Sequence[str] = ()  # planners some ordering compares (default: all); only
    # these are re-run along the sweeps
    jitter: int = 0
    keys: dict[tuple, tuple] = field(default_factory=dict)  # (sweep, value, planner) -> key

    def build(self, m: Matrix) -> None:
        w = Worlds(self.name, self.scenario)
        labels = {"scenario_key": self.name}
        for p in self.planners:
            self.keys[("base", None, p)] = m.add(*w.get(None, None), p, {}, labels,
                                                 self.keep_trajectory)
        for k, sc in enumerate(jittered_starts(self.scenario, self.jitter)
                               if self.jitter else []):
            text = dumps_scenario(sc)
            for p in self.planners:
                self.keys[("jitter", k, p)] = m.add(f"{w.base_tag()}/jitter{k}", text, p, {},
                                                    {**labels, "jitter": k})
        for sw in self.sweeps:
            for v in sw.values:
                val = sw.resolve(v, w.res0)
                world = w.get(sw, val)
                if world is None:
                    continue
                for p in self.needed or self.planners:
                    if sw.scenario_field and sw.scenario_path != "map.resolution" \
                            and p not in sw.planners:
                        continue
                    if not (sw.scenario_field or p in sw.planners or p in MPCS):
                        # a geometric planner has no MPC parameters: its base run stands
                        self.keys[(sw.name, v, p)] = self.keys[("base", None, p)]
                        continue
                    self.keys[(sw.name, v, p)] = m.add(
                        *world, p, _override(p, sw, val, {}, every_mpc=True, cell=v == CELL),
                        labels)

    def row(self, m: Matrix, sweep: str, value: Any, planner: str) -> dict[str, Any] | None:
        k = self.keys.get((sweep, value, planner))
        return None if k is None else m[k]

    def jittered(self, m: Matrix, planner: str) -> list[dict[str, Any]]:
        """The planner's rows from the jittered starts, in start order."""
        return [m[self.keys[("jitter", k, planner)]] for k in range(self.jitter)
                if ("jitter", k, planner) in self.keys]


def sweeps_for(planners: Sequence[str], sweeps: Sequence[Sweep]) -> list[Sweep]:
    """The sweeps that change at least one of these planners (and that the planners
    support: a parameter not in this build is left out rather than faked)."""
    out = []
    for sw in sweeps:
        varied = [p for p in sw.planners if p in planners]
        if varied and all(supports(p, k) for p in varied
                          for k in ([] if sw.scenario_field else [sw.key])
                          + [f for f, _ in sw.fixed]):
            out.append(sw)
    return out
