"""One small protocol for every planner, one registry, and parameter parsing.

A planner is built from its frozen parameter dataclass and the world it plans in
(`WorldSpec`), then called once per planner step with an `Observation`; it answers a
`Decision`. Fields are the planner's own business: it recomputes them when the known
map's version changes, inside `step`, so the cost is part of the step's timing.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from planner.sensing.sonar import KnownMap
from planner.world.geometry import MovingObstacle
from planner.world.grid import Grid


class ParamError(ValueError):
    """An unknown or malformed planner parameter; the message names it."""


@dataclass(frozen=True)
class WorldSpec:
    """What a planner may know up front: the grid, the goal and the map size."""

    grid: Grid
    goal: tuple[float, float]
    goal_tolerance: float
    width: float
    height: float
    seed: int = 0


@dataclass
class Observation:
    """The vehicle at a planner step: time, pose, velocity, known map and tracks."""

    t: float
    x: float
    y: float
    psi: float
    u: float
    r: float
    known: KnownMap
    tracks: list[MovingObstacle]
    u_prev: float = 0.0  # the previous step's velocity reference (increment limits)
    r_prev: float = 0.0
    current: tuple[float, float] = (0.0, 0.0)  # water velocity (m/s) here at the step's start


@dataclass
class Decision:
    """A planner's answer: the velocity reference and what it found on the way."""

    u: float
    r: float
    predicted: np.ndarray  # (p + 1, 3) predicted poses [x, y, psi], row 0 = now
    solver: str
    solver_status: str
    iterations: int = 0
    cbf_margin: float = float("inf")  # min over i of h_{i+1} - (1 - gamma) h_i
    no_reversing_margin: float = float("inf")  # t_c(now) - t_c(end)
    h: float = float("nan")
    t_c: float = float("nan")
    fallback: str | None = None
    field_updated: bool = False
    field_ms: float = 0.0
    candidates: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    path: np.ndarray | None = None  # (m, 2) waypoints from the pose: follow them kinematically
    # at speed u (geometric planners); None: track (u, r) through the dynamics (MPC)


class Planner(Protocol):
    """What every planner has. `Params` is a frozen dataclass with at least `dt`, the
    planner step in seconds; optional capabilities are the protocols below."""

    name: ClassVar[str]
    Params: ClassVar[type]
    params: Any  # an instance of Params

    def __init__(self, params: Any, world: WorldSpec) -> None: ...

    def step(self, obs: Observation) -> Decision: ...


# -- optional capabilities: what some planners can do beyond `step` --------------------
@runtime_checkable
class HasFields(Protocol):
    """A planner that plans on the arrival time `arrival` (T_C) and the barrier
    `barrier` (h), recomputed by `update_fields(obs)` (True when a field changed)."""

    arrival: Any  # planner.fields.arrival_time.ArrivalTime | None before the first step
    barrier: Any  # planner.fields.barrier.BarrierField | None before the first step

    def update_fields(self, obs: Observation) -> bool: ...


@runtime_checkable
class Inspectable(Protocol):
    """A planner that can show, without changing its state, every candidate it weighs
    at an observation (`Decision.candidates` set)."""

    def inspect(self, obs: Observation) -> Decision: ...


@runtime_checkable
class HasStats(Protocol):
    """A planner that reports run-level figures (planning time, replans, training)."""

    def stats(self) -> dict[str, Any]: ...


REGISTRY: dict[str, type] = {}


ENTRY_POINTS = "auv_sandbox.planners"  # a package's planners: a module or a class each


def register(cls: type) -> type:
    """Class decorator: make a planner available by its `name` (in files, the CLI, the
    API and the live view). Refuses a class that breaks the protocol."""
    params = getattr(cls, "Params", None)
    if not isinstance(getattr(cls, "name", None), str) or not dataclasses.is_dataclass(params):
        raise TypeError(f"{cls.__name__}: a planner needs a str `name` and a dataclass `Params`")
    if "dt" not in {f.name for f in dataclasses.fields(params)}:
        raise TypeError(f"{cls.__name__}.Params: needs `dt`, the planner step in seconds")
    REGISTRY[cls.name] = cls
    return cls


def planner_class(name: str) -> type:
    _load_builtin()
    try:
        return REGISTRY[name]
    except KeyError:
        known = ", ".join(sorted(REGISTRY))
        raise ParamError(f"planner.name: unknown planner '{name}' (available: {known})") from None


def param_names(name: str) -> set[str]:
    """The parameter names of a registered planner. Raises ParamError if unknown."""
    return {f.name for f in dataclasses.fields(planner_class(name).Params)}


@functools.cache
def _load_builtin() -> None:
    """Import the planners of planner/planners/ and those of installed packages (entry
    point group `auv_sandbox.planners`: a module that registers its planners, or a
    planner class); once per process."""
    import importlib
    import pkgutil
    from importlib.metadata import entry_points

    import planner.planners as pkg

    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name != "base" and not mod.name.startswith("_"):  # _x: helpers, not planners
            importlib.import_module(f"planner.planners.{mod.name}")
    for ep in entry_points(group=ENTRY_POINTS):
        obj = ep.load()
        if isinstance(obj, type) and obj.__dict__.get("name") not in REGISTRY:
            register(obj)


def available() -> list[str]:
    _load_builtin()
    return sorted(REGISTRY)


def _coerce(name: str, tp: Any, value: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _coerce(name, args[0], value)
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ParamError(f"planner.params.{name}: must be one of {list(choices)}")
        return value
    try:
        if tp is bool:
            if isinstance(value, str):
                if value.lower() in ("1", "true", "yes", "on"):
                    return True
                if value.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(value)
            if not isinstance(value, bool | int):
                raise ValueError(value)
            return bool(value)
        if tp is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError(value)
            return int(value)
        if tp is float:
            if isinstance(value, bool):
                raise ValueError(value)
            v = float(value)
            if not np.isfinite(v):
                raise ValueError(value)
            return v
        if tp is str:
            return str(value)
    except (TypeError, ValueError):
        raise ParamError(
            f"planner.params.{name}: {value!r} is not a valid {tp.__name__}"
        ) from None
    return value


def parse_params(params_cls: type, overrides: dict[str, Any], planner: str = "") -> Any:
    """Build a frozen params dataclass from name -> value overrides (strings allowed)."""
    fields = {f.name: f for f in dataclasses.fields(params_cls)}
    hints = typing.get_type_hints(params_cls)
    values = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ParamError(
                f"planner.params.{key}: unknown parameter for {planner or params_cls.__name__} "
                f"(known: {', '.join(sorted(fields))})"
            )
        values[key] = _coerce(key, hints[key], value)
    try:
        return params_cls(**values)
    except ValueError as exc:
        raise ParamError(str(exc)) from None


def check_range(name: str, value: float, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False) -> None:
    """Raise ParamError naming `name` if value is outside [lo, hi] (or (lo, hi])."""
    if lo is not None and (value < lo or (lo_open and value <= lo)):
        raise ValueError(f"planner.params.{name}: must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and value > hi:
        raise ValueError(f"planner.params.{name}: must be <= {hi}")


def make_planner(name: str, overrides: dict[str, Any], world: WorldSpec) -> Planner:
    cls = planner_class(name)
    return cls(parse_params(cls.Params, overrides, name), world)
