"""One small protocol for every planner, one registry, and parameter parsing.

A planner is built from its frozen parameters (a strict pydantic dataclass made by
`typed_params`, or a plain frozen dataclass of another package's planner) and the world it plans in
(`WorldSpec`), then called once per planner step with an `Observation`; it answers a
`Decision`. Fields are the planner's own business: it recomputes them when the known
map's version changes, inside `step`, so the cost is part of the step's timing.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, create_model
from pydantic.dataclasses import dataclass as pydantic_dataclass
from pydantic.dataclasses import is_pydantic_dataclass

from planner.sensing.sonar import KnownMap
from planner.world.geometry import MovingObstacle
from planner.world.grid import Grid


class ParamError(ValueError):
    """An unknown or malformed planner parameter: `planner.params.<name>: <problem>`.
    The message is the first problem; `errors` holds them all."""

    def __init__(self, errors: str | list[str]):
        self.errors = [errors] if isinstance(errors, str) else list(errors)
        super().__init__(self.errors[0] if self.errors else "planner.params: invalid")


@dataclass(frozen=True)
class WorldSpec:
    """What a planner may know up front: the grid, the goal and the map size."""

    grid: Grid  # a planner.world.grid3d.Grid3D in a 3D world (map.depth)
    goal: tuple[float, float]  # (x, y, z) in a 3D world
    goal_tolerance: float
    width: float
    height: float
    seed: int = 0
    heave: Any = None  # a 3D world's heave limits (planner.vehicle.heave.Heave)

    @property
    def is_3d(self) -> bool:
        return self.grid is not None and len(self.grid.shape) == 3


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
    # a 3D world's: the height (m, up positive), vertical speed and its last reference,
    # the current's vertical part (m/s)
    z: float = 0.0
    w: float = 0.0
    w_prev: float = 0.0
    current_z: float = 0.0


@dataclass
class Decision:
    """A planner's answer: the velocity reference and what it found on the way."""

    u: float
    r: float
    predicted: np.ndarray  # (p + 1, 3) predicted poses [x, y, psi], row 0 = now; in a 3D
    # world (p + 1, 4) [x, y, psi, z]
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
    w: float = 0.0  # a 3D world's vertical speed reference, m/s


class Planner(Protocol):
    """What every planner has. `Params` is a frozen dataclass (`typed_params`: typed,
    bounded, described; or plain) with at least `dt`, the planner step in seconds;
    optional capabilities are the protocols below."""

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
DEPTH_REGISTRY: dict[str, type] = {}  # the planners that plan in a 3D world, by name

DEFAULT_PLANNER = "mpc-fmcbf"  # the paper's method: the planner a file names by default
# (planner/contract/scenario.py), whose fields are shown for planners without their own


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


def register_depth(cls: type) -> type:
    """Class decorator: the planner that `cls.name` names in a 3D world (map.depth); its
    `Params` are the 2D planner's (a name registered for 2D with `register` too), and its
    static `check_params(params)` raises ParamError for what it cannot do in 3D."""
    DEPTH_REGISTRY[cls.name] = cls
    return cls


def planner_class(name: str, depth: bool = False) -> type:
    """The planner registered as `name`; `depth`: its 3D one (ParamError naming
    planner.name when it plans in 2D only)."""
    _load_builtin()
    if depth and name in REGISTRY and name not in DEPTH_REGISTRY:
        raise ParamError(f"planner.name: '{name}' plans in 2D only; a 3D world (map.depth) "
                         f"needs one of: {', '.join(sorted(DEPTH_REGISTRY))}")
    if depth and name in DEPTH_REGISTRY:
        return DEPTH_REGISTRY[name]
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


# -- typed parameters ---------------------------------------------------------------------
PARAMS_CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
"""Every planner's parameters are strict: "0.2" or true is refused where a number is
expected, 1 where a bool is (an int is taken for a float: JSON's 1 is YAML's 1.0);
an infinite or NaN number is refused."""


def param(description: str, unit: str | None = None, **bounds: Any) -> Any:
    """A parameter's description, unit (None: dimensionless or a choice) and bounds
    (pydantic's gt / ge / lt / le), for `Annotated[type, param(...)] = default`; all of
    them land in the JSON Schema, and the dataclass field keeps its plain default."""
    extra = {"unit": unit} if unit else None
    return Field(description=description, json_schema_extra=extra, **bounds)


def typed_params(cls: type) -> type:
    """Class decorator: a planner's parameters as a frozen, strict pydantic dataclass
    whose constructor (and `dataclasses.replace`) raises ParamError with
    `planner.params.<name>: <problem>` messages. A check across fields goes in
    `__post_init__` and raises ValueError("planner.params.<name>: <problem>")."""
    cls = pydantic_dataclass(cls, frozen=True, config=PARAMS_CONFIG)
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        try:
            init(self, *args, **kwargs)
        except ValidationError as exc:
            raise ParamError(_messages(exc)) from None

    cls.__init__ = __init__
    return cls


def _messages(exc: ValidationError) -> list[str]:
    """pydantic's errors as `planner.params.<name>: <problem>` (a check across fields
    names its own field in its message)."""
    out = []
    for e in exc.errors():
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] != "value_error" and not e["type"].startswith(("greater", "less")):
            got = repr(e["input"])  # a wrong type or choice: say what came
            msg += f" (got {got if len(got) <= 60 else got[:57] + '...'})"
        loc = ".".join(str(p) for p in e["loc"])
        out.append(f"planner.params.{loc}: {msg}" if loc else msg)
    return out


def is_typed(params_cls: type) -> bool:
    """Whether a Params class is a pydantic dataclass (`typed_params`); a plain frozen
    dataclass (a third-party planner's) is checked through `_plain_model`."""
    return is_pydantic_dataclass(params_cls)


@functools.cache
def _plain_model(params_cls: type) -> type[BaseModel]:
    """A strict pydantic model of a plain dataclass's fields (their annotations and
    defaults): its JSON Schema and the type checks before its own `__post_init__`."""
    hints = typing.get_type_hints(params_cls)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(params_cls):
        default = (f.default if f.default is not dataclasses.MISSING
                   else f.default_factory() if f.default_factory is not dataclasses.MISSING
                   else ...)
        fields[f.name] = (hints[f.name], Field(default, description=_doc(f)))
    doc = params_cls.__doc__  # dataclasses write the signature where there is none
    doc = None if doc and doc.startswith(f"{params_cls.__name__}(") else doc
    return create_model(params_cls.__name__, __config__=PARAMS_CONFIG, __doc__=doc, **fields)


def _doc(f: dataclasses.Field) -> str | None:
    return f.metadata.get("description") if f.metadata else None


def params_schema(params_cls: type) -> dict[str, Any]:
    """The JSON Schema of a Params class: types, bounds, units, descriptions, defaults."""
    return copy.deepcopy(_params_schema(params_cls))


@functools.cache
def _params_schema(params_cls: type) -> dict[str, Any]:
    if is_typed(params_cls):
        return TypeAdapter(params_cls).json_schema()
    return _plain_model(params_cls).model_json_schema()


def params_core_schema(params_cls: type) -> Any:
    """The pydantic core schema of a Params class (for a model that embeds its JSON
    Schema, as the scenario's `planner.params` does)."""
    if is_typed(params_cls):
        return TypeAdapter(params_cls).core_schema
    return _plain_model(params_cls).__pydantic_core_schema__


def parse_params(params_cls: type, overrides: dict[str, Any], planner: str = "") -> Any:
    """Build a Params instance from name -> value overrides, strictly typed (JSON values:
    no "0.2" for a number). Raises ParamError naming the first bad parameter."""
    names = {f.name for f in dataclasses.fields(params_cls)}
    for key in overrides:
        if key not in names:
            raise ParamError(
                f"planner.params.{key}: unknown parameter for {planner or params_cls.__name__} "
                f"(known: {', '.join(sorted(names))})"
            )
    if is_typed(params_cls):
        return params_cls(**overrides)  # raises ParamError
    try:
        checked = _plain_model(params_cls)(**overrides)
    except ValidationError as exc:
        raise ParamError(_messages(exc)) from None
    try:
        return params_cls(**{k: getattr(checked, k) for k in overrides})
    except (TypeError, ValueError) as exc:
        raise ParamError(str(exc)) from None


def make_planner(name: str, overrides: dict[str, Any], world: WorldSpec) -> Planner:
    cls = planner_class(name, depth=world.is_3d)
    return cls(parse_params(cls.Params, overrides, name), world)
