"""The scenario file contract (format 1, see docs/scenario-format.md).

Pydantic models that load, validate and save scenario files exactly as the contract
defines them. Units are metres, seconds and radians; x east, y north, the map's
lower-left corner at (0, 0), heading counter-clockwise from +x.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from planner.contract.base import (  # noqa: F401  (re-exported: the contract's names)
    MAX_COORD,
    MAX_SUBSTEPS,
    Coord,
    Length,
    Point,
    ScenarioError,
    _Model,
)
from planner.contract.depth import SEABED_KINDS, DepthModel, DepthSpec, Height, Seabed, Velocity
from planner.contract.extras import (  # noqa: F401  (re-exported: the contract's names)
    Environment,
    GridCurrent,
    ModelError,
    SonarNoise,
    UniformCurrent,
    VehicleSpec,
    VortexCurrent,
)
from planner.contract.jsonvalue import path_join, plain_json

PLANNER_NAMES = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc", "astar", "fmm", "qlearning")  # built in;
# a file may name any registered planner (planner.planners.base.available())
BLOCKED_CHARS = frozenset("#@")
RASTER_CHARS = frozenset("#@.")

# Bounds that keep every run finite; the REST API applies tighter ones of its own.
MAX_GRID_CELLS = 4_000_000
MAX_MAX_TIME = 36_000.0


class MapSpec(DepthModel):
    _absent_fields = ("depth",)
    width: float = Field(gt=0, le=MAX_COORD, strict=True, description="Extent along x in metres.")
    height: float = Field(gt=0, le=MAX_COORD, strict=True,
                          description="Extent along y in metres.")
    resolution: float = Field(0.5, gt=0, strict=True,
                              description="Field grid cell size in metres.")
    depth: DepthSpec | None = Field(
        None, description="The vertical extent of a 3D world (docs/depth.md); absent: 2D.")

    @model_validator(mode="after")
    def _grid_size(self) -> MapSpec:
        if min(self.width, self.height) < self.resolution:
            raise ValueError(
                f"width and height must be at least one resolution cell ({self.resolution} m)"
            )
        cells = (self.width / self.resolution + 1) * (self.height / self.resolution + 1)
        if self.depth is not None:  # a 3D world: nodes of every layer
            cells *= self.depth.layers
        if cells > MAX_GRID_CELLS:
            raise ValueError(
                f"grid of {cells:.0f} cells exceeds {MAX_GRID_CELLS}; use a coarser resolution"
            )
        return self

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (ny, nx) of the node grid."""
        from planner.world.grid import node_shape

        return node_shape(self.width, self.height, self.resolution)


class Start(DepthModel):
    _absent_fields = ("z",)
    x: Coord
    y: Coord
    z: Height | None = None
    heading: float = Field(0.0, strict=True, description="Radians, counter-clockwise from +x.")

    @field_validator("heading")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be finite")
        return v


class Goal(DepthModel):
    _absent_fields = ("z",)
    x: Coord
    y: Coord
    z: Height | None = None
    tolerance: float = Field(1.0, gt=0, le=MAX_COORD, strict=True,
                             description="Radius in metres that counts as reached.")


class _Extent(DepthModel):
    """An obstacle's vertical extent in a 3D world; absent: seabed to surface."""

    _absent_fields = ("z_min", "z_max")
    z_min: Height | None = None
    z_max: Height | None = None


class _Moving(_Extent):
    velocity: Velocity | None = Field(
        None, description="Constant velocity in m/s; absent means static.")

    @property
    def moving(self) -> bool:
        return self.velocity is not None and any(v != 0 for v in self.velocity)


class PolygonObstacle(_Moving):
    kind: Literal["polygon"]
    points: list[Point] = Field(min_length=3, max_length=10_000)

    @field_validator("points")
    @classmethod
    def _simple(cls, pts: list[Point]) -> list[Point]:
        from shapely.geometry import Polygon

        poly = Polygon(pts)
        if not poly.is_valid or poly.area <= 0:
            raise ValueError("must be a simple polygon (vertices in order, no self-crossing)")
        return pts


class CircleObstacle(_Moving):
    kind: Literal["circle"]
    center: Point
    radius: Length


class RasterObstacle(_Extent):
    kind: Literal["raster"]
    origin: Point = (0.0, 0.0)
    cell: float = Field(gt=0, le=MAX_COORD, strict=True,
                        description="Raster cell size in metres.")
    rows: list[str] = Field(min_length=1, max_length=4000)

    @field_validator("rows")
    @classmethod
    def _rows(cls, rows: list[str]) -> list[str]:
        width = len(rows[0])
        if width == 0 or width > 4000:
            raise ValueError(f"rows must have 1 to 4000 characters, row 0 has {width}")
        for k, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(f"row {k} has {len(row)} characters, row 0 has {width}")
            bad = set(row) - RASTER_CHARS
            if bad:
                raise ValueError(f"row {k} has characters {sorted(bad)}; use '#', '@' or '.'")
        return rows


Obstacle = Annotated[
    PolygonObstacle | CircleObstacle | RasterObstacle, Field(discriminator="kind")
]


class Sensing(DepthModel):
    _absent_fields = ("vertical_aperture",)
    mode: Literal["global", "local"] = "global"
    sonar_range: float = Field(30.0, gt=0, le=MAX_COORD, strict=True,
                               description="Sonar range in metres.")
    sonar_period: float = Field(
        1.0,
        gt=0,
        le=3600,
        strict=True,
        description="Seconds between sonar scans (extension): the known map changes at most "
        "this often, which bounds field recomputation.",
    )
    noise: SonarNoise | None = Field(
        None, description="Sonar noise (extension); absent: perfect detections.")
    track_movers: bool = Field(
        False, description="True: moving obstacles' velocities are estimated from "
        "detections (a Kalman filter per track), not given (extension).")
    vertical_aperture: float | None = Field(
        None, gt=0, le=math.pi / 2, strict=True, description="A 3D world's sonar: "
        "half-angle above and below the horizontal plane, rad; absent: pi/2 (a sphere).")


def _registered_names(schema: dict[str, Any]) -> None:
    from planner.planners.base import available

    schema["enum"] = available()  # the registry at schema time, entry-point planners too


class PlannerSpec(_Model):
    name: str = Field("mpc-fmcbf", max_length=100, json_schema_extra=_registered_names,
                      description="A registered planner (`auv-sandbox run --help` lists them).")
    params: dict[str, Any] = Field(
        default_factory=dict, description="The planner's parameters (typed per planner in "
        "the JSON Schema; defaults for those not given).")

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: Any) -> dict[str, Any]:
        """`params` typed per planner: one `oneOf` branch a registered planner, told
        apart by `name` (a `const`; only the default planner's branch may omit it)."""
        from planner.planners.base import available, params_core_schema, planner_class

        ref = handler(core_schema)
        schema = handler.resolve_ref_schema(ref)
        default = cls.model_fields["name"].default
        branches = []
        for name in available():
            branch = {"title": f"planner {name}", "type": "object", "properties": {
                "name": {"const": name},
                "params": handler(params_core_schema(planner_class(name).Params))}}
            if name != default:
                branch["required"] = ["name"]
            branches.append(branch)
        schema["oneOf"] = branches
        return ref

    @field_validator("name")
    @classmethod
    def _registered(cls, name: str) -> str:
        from planner.planners.base import ParamError, planner_class

        try:
            planner_class(name)
        except ParamError as exc:
            raise ValueError(str(exc).removeprefix("planner.name: ")) from None
        return name


class Simulation(_Model):
    dt: float = Field(0.01, gt=0, le=0.1, strict=True,
                      description="Dynamics and tracking step in seconds.")
    max_time: float = Field(400.0, gt=0, le=MAX_MAX_TIME, strict=True,
                            description="Simulated seconds.")
    seed: int = Field(0, ge=0, le=2**32 - 1, strict=True)
    model_error: ModelError = Field(default_factory=ModelError)

    @model_validator(mode="after")
    def _bounded(self) -> Simulation:
        n = self.max_time / self.dt
        if n > MAX_SUBSTEPS:
            raise ValueError(
                f"max_time / dt = {n:.3g} sub-steps exceeds {MAX_SUBSTEPS:,}; "
                "raise dt or lower max_time"
            )
        return self


class Scenario(DepthModel):
    """One world: map, start, goal, obstacles, sensing, planner and simulation settings."""

    _absent_fields = ("seabed",)
    format: Literal[1]
    name: str = "unnamed"
    description: str = ""
    map: MapSpec
    start: Start
    goal: Goal
    obstacles: list[Obstacle] = Field(max_length=10_000)
    sensing: Sensing = Field(default_factory=Sensing)
    planner: PlannerSpec = Field(default_factory=PlannerSpec)
    simulation: Simulation = Field(default_factory=Simulation)
    environment: Environment = Field(default_factory=Environment)
    vehicle: VehicleSpec = Field(default_factory=VehicleSpec)
    metadata: dict[str, Any] = Field(
        default_factory=dict, description="Free-form data for tools (extension)."
    )
    seabed: Seabed | None = Field(
        None, description="A 3D world's seabed (docs/depth.md); absent: map.depth.bottom.")

    @model_validator(mode="before")
    @classmethod
    def _plain_json(cls, data: Any) -> Any:
        return plain_json(data)

    @field_validator("format", mode="before")
    @classmethod
    def _format_is_the_integer_1(cls, v: Any) -> Any:
        if type(v) is not int:  # Literal[1] takes true and 1.0, even in strict mode
            raise ValueError("only format 1 is supported by this version")
        return v

    @model_validator(mode="after")
    def _placement(self) -> Scenario:
        from planner.contract.depth import check_world
        from planner.world.geometry import moving_obstacles, static_union

        check_world(self)  # the depth fields: none in 2D; a 3D world's own placement
        for label, p in (("start", self.start), ("goal", self.goal)):
            if not (0 <= p.x <= self.map.width and 0 <= p.y <= self.map.height):
                raise ValueError(
                    f"{label}: ({p.x}, {p.y}) lies outside the "
                    f"{self.map.width} x {self.map.height} m map"
                )
        if self.is_3d:
            return self._planner_params()
        static = static_union(self)
        for label, p in (("start", self.start), ("goal", self.goal)):
            hit = static.hit_index(p.x, p.y)
            if hit is None:
                for m in moving_obstacles(self):
                    if m.signed_distance(p.x, p.y, 0.0) < 0:
                        hit = m.index
            if hit is not None:
                raise ValueError(f"{label}: lies inside obstacles[{hit}]")
        hull = self.vehicle.radius
        if hull > 0:
            st = self.start
            for g, i in zip(static.parts, static.indices, strict=True):
                if g.distance(_point(st.x, st.y)) < hull:
                    raise ValueError(f"start: the hull (vehicle.radius {hull} m) overlaps "
                                     f"obstacles[{i}]")
            for m in moving_obstacles(self):
                if m.signed_distance(st.x, st.y, 0.0) < hull:
                    raise ValueError(f"start: the hull (vehicle.radius {hull} m) overlaps "
                                     f"obstacles[{m.index}]")
        return self._planner_params()

    def _planner_params(self) -> Scenario:
        from planner.planners.base import ParamError, parse_params, planner_class

        try:
            cls = planner_class(self.planner.name, depth=self.is_3d)
            parsed = parse_params(cls.Params, self.planner.params, self.planner.name)
            if self.is_3d:  # what a 3D planner cannot do with these parameters
                cls.check_params(parsed)
        except ParamError as exc:
            raise ValueError(str(exc)) from None
        return self

    @property
    def is_3d(self) -> bool:
        """A world with depth (`map.depth`, docs/depth.md)."""
        return self.map.depth is not None

    def with_changes(self, **changes: Any) -> Scenario:
        """A validated copy with top-level fields replaced (nested dicts are parsed)."""
        data = self.model_dump(mode="json")
        data.update(changes)
        return parse_scenario(data)


# pydantic's tags for union members and wrapped validators; not fields of the file.
_TAGS = frozenset({"polygon", "circle", "raster", "str", "int", "float", "bool", "dict",
                   "list", "none"})
_FIELD = re.compile(r"^[A-Za-z_][\w]*(\[\d+\]|\.[A-Za-z_][\w]*)*$")


@functools.cache
def _model_names() -> frozenset[str]:
    """Class names of the models here: pydantic names union members by them."""
    return frozenset(c.__name__ for c in (Scenario, MapSpec, Start, Goal, PolygonObstacle,
                                          CircleObstacle, RasterObstacle, Sensing,
                                          PlannerSpec, Simulation))


def _point(x: float, y: float):
    from shapely.geometry import Point as ShapelyPoint

    return ShapelyPoint(x, y)


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            continue
        text = str(part)
        if text in _TAGS or text in _model_names() or "[" in text:
            continue  # a union member or validator tag ('Scenario', 'function-after[...]')
        if out.endswith("current") and text in ("uniform", "vortex", "grid"):
            continue  # the tag of environment.current's kind, not a field
        if out.endswith("seabed") and text in SEABED_KINDS:
            continue  # the tag of seabed's kind
        out = path_join(out, text)
    return out or "(root)"


def error_messages(errors: Iterable[dict[str, Any]], prefix: str = "") -> list[str]:
    """pydantic errors as 'runs[0].obstacles[2].radius: problem' strings: the full path,
    with the field a model-level validator names ('start: lies inside ...') appended to
    the container it was raised in."""
    msgs = []
    for err in errors:
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        loc = _format_loc(tuple(err.get("loc", ())))
        if prefix:
            loc = prefix if loc == "(root)" else (prefix + loc if loc.startswith("[")
                                                  else f"{prefix}.{loc}")
        ctx = err.get("ctx") or {}
        if (err.get("type") == "literal_error" and loc.rsplit(".", 1)[-1] == "format"
                and str(ctx.get("expected")) == "1"):
            msg = "only format 1 is supported by this version"
        field, sep, rest = msg.partition(": ")
        if sep and err.get("type") == "value_error" and _FIELD.match(field.split("(")[0]):
            inner = field if loc == "(root)" else (loc + field if field.startswith("[")
                                                   else f"{loc}.{field}")
            msgs.append(f"{inner}: {rest}")  # model-level errors name their field
        else:
            msgs.append(f"{loc}: {msg}")
    return msgs


def format_errors(exc: ValidationError, prefix: str = "") -> list[str]:
    """'obstacles[2].radius: Input should be greater than 0'-style messages."""
    return error_messages(exc.errors(), prefix)


def parse_scenario(data: Any) -> Scenario:
    """Validate a decoded JSON object; raises ScenarioError naming each bad field."""
    if not isinstance(data, dict):
        raise ScenarioError(["(root): a scenario must be a JSON object"])
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_errors(exc)) from None


def loads_scenario(text: str) -> Scenario:
    """Parse JSON (or YAML with the same structure, when PyYAML is installed)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        try:
            import yaml  # type: ignore[import-untyped]
        except ImportError:
            raise ScenarioError([f"(file): not valid JSON: {exc}"]) from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as yexc:
            raise ScenarioError([f"(file): neither JSON nor YAML: {yexc}"]) from None
    return parse_scenario(data)


def scenario_dir() -> Path:
    """The folder of bundled scenarios (the repo's scenarios/ or the installed copy)."""
    here = Path(__file__).resolve().parents[1]  # planner/
    for cand in (here.parent / "scenarios", here / "_scenarios"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("bundled scenarios folder not found")


def bundled_names(depth: bool | None = None) -> list[str]:
    """The bundled scenarios; `depth` True / False: only the 3D / 2D ones (map.depth)."""
    names = sorted(p.stem for p in scenario_dir().glob("*.json"))
    if depth is None:
        return names
    return [n for n in names if bool(json.loads((scenario_dir() / f"{n}.json").read_text(
        encoding="utf-8")).get("map", {}).get("depth")) == depth]


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a bundled scenario by name, or a file by path."""
    path = Path(name_or_path)
    if not path.is_file():  # a folder of the same name must not hide a bundled scenario
        cand = scenario_dir() / f"{name_or_path}.json"
        if not cand.exists():
            raise ScenarioError(
                [
                    f"scenario: '{name_or_path}' is neither a file nor a bundled scenario "
                    f"(bundled: {', '.join(bundled_names())})"
                ]
            )
        path = cand
    if path.stat().st_size > 64 * 1024 * 1024:
        raise ScenarioError([f"(file): {path} is larger than 64 MiB"])
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([f"(file): cannot read {path}: {exc}"]) from None
    return loads_scenario(text)


def dumps_scenario(scenario: Scenario) -> str:
    return json.dumps(scenario.model_dump(mode="json", exclude_defaults=False), indent=2) + "\n"


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write atomically, so a crash never leaves a half-written file."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(dumps_scenario(scenario), encoding="utf-8")
    tmp.replace(path)


def json_schema() -> dict[str, Any]:
    return Scenario.model_json_schema()
