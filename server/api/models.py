"""Wire types of the REST API: request bodies (`...Create`, `...Request`) and response
bodies (`...Public`) kept apart. Scenarios themselves are the library's `Scenario`, the
file contract of docs/scenario-format.md."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, model_validator

from planner.contract.jsonvalue import plain_json
from planner.contract.scenario import Scenario
from server.api.problems import FieldError

Seed = Annotated[int, Field(ge=0, le=2**32 - 1, strict=True)]  # as simulation.seed: 7, not "7"

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
RunStatus = JobStatus


def when(ts: float | None) -> datetime | None:
    return None if ts is None else datetime.fromtimestamp(ts, UTC)


# -- requests ---------------------------------------------------------------------------


def _scenario_form(v: Any) -> str:
    """A job's scenario is a name (a string) or an object: the errors are the form's own,
    not those of both forms ('Input should be a valid string' beside a bad scenario)."""
    return "str" if isinstance(v, str) else "Scenario"  # tags the error formatter skips


class JobCreate(BaseModel):
    """A batch: either a sweep (`scenario` + optional `planners`, `sweep`, `seeds`; the
    cartesian product is run) or an explicit list of `runs` (scenarios)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"scenario": "narrow-waterway", "planners": ["mpc-fmcbf"],
         "sweep": {"gamma": [0.035, 0.15]}, "seeds": [0, 1]}]})

    label: str | None = Field(None, max_length=200, description="Free text shown in lists.")
    scenario: Annotated[Annotated[Scenario, Tag("Scenario")] | Annotated[str, Tag("str")],
                        Discriminator(_scenario_form)] | None = Field(
        None, description="A scenario object, or the name of a bundled scenario.")
    planners: list[str] | None = Field(
        None, min_length=1, description="Planner names (default: the scenario's).")
    sweep: dict[str, list[Any]] | None = Field(
        None, description="Planner parameter -> values; each planner sweeps the "
        "parameters it has.")
    seeds: list[Seed] | None = Field(None, min_length=1,
                                    description="simulation.seed values (default: the "
                                    "scenario's).")
    runs: list[Scenario] | None = Field(None, min_length=1,
                                        description="Scenarios to run as they are.")

    @model_validator(mode="before")
    @classmethod
    def _plain_json(cls, data: Any) -> Any:
        return plain_json(data)  # in-process callers (the live view) get a REST body's checks

    @model_validator(mode="after")
    def _one_form(self) -> JobCreate:
        if (self.scenario is None) == (self.runs is None):
            raise ValueError("scenario: give either 'scenario' (a sweep) or 'runs', not both "
                             "and not neither")
        if self.runs is not None:
            for name in ("planners", "sweep", "seeds"):
                if getattr(self, name) is not None:
                    raise ValueError(f"{name}: only allowed with 'scenario', not with 'runs'")
        for key, values in (self.sweep or {}).items():
            if not values:
                raise ValueError(f"sweep.{key}: give at least one value")
        return self


class FieldsRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scenario: Scenario
    t: float | None = Field(None, ge=0, le=1e6, strict=True,
                            description="Time in s for moving obstacles.")


# -- responses --------------------------------------------------------------------------


class StepTime(BaseModel):
    median: float
    p95: float
    max: float


class MetricsPublic(BaseModel):
    """The contract's metrics (docs/scenario-format.md, "Results") and extensions."""

    model_config = ConfigDict(extra="allow")

    reached: bool
    collided: bool
    min_clearance: float | None
    path_length: float
    travel_time: float
    steps: int
    step_time_ms: StepTime
    infeasible_steps: int
    planner: str
    status: str | None = None


class TrajectoryPublic(BaseModel):
    """The vehicle's true state, arrays of equal length (t in s, x/y in m, heading in
    rad, u in m/s, r in rad/s; a 3D world's also z in m and w in m/s)."""

    model_config = ConfigDict(extra="allow")  # a 3D world's z and w (docs/depth.md)

    model_config = ConfigDict(extra="allow")

    t: list[float | None]
    x: list[float | None]
    y: list[float | None]
    heading: list[float | None]
    u: list[float | None]
    r: list[float | None]


class TrajectoryPage(BaseModel):
    """Which samples of the stored trajectory `trajectory` holds."""

    offset: int = Field(description="Index of its first sample.")
    limit: int = Field(description="Most samples asked for.")
    samples: int = Field(description="Samples stored for this run.")
    stride: int = Field(description="1, or the run recorded more than AUV_MAX_RUN_RESULT_"
                        "BYTES holds and every stride-th sample (and the last) was kept.")
    recorded: int = Field(description="Samples the run recorded.")
    next: str | None = Field(None, description="URL of the next page, if any.")


class PlanPublic(BaseModel):
    scenario: str
    planner: str
    metrics: MetricsPublic
    trajectory: TrajectoryPublic


class MapPublic(BaseModel):
    width: float
    height: float
    resolution: float


class ScenarioSummary(BaseModel):
    name: str
    description: str
    map: MapPublic
    obstacles: int
    sensing: str
    planner: str
    href: str


class ScenarioList(BaseModel):
    items: list[ScenarioSummary]


class ValidationPublic(BaseModel):
    valid: bool
    errors: list[FieldError] = Field(default_factory=list, description="The first 20.")
    error_count: int = Field(0, description="How many errors were found.")
    notes: list[str] = Field(default_factory=list,
                             description="Fine but worth knowing, e.g. 'too large for "
                             "POST /api/plan; submit it as a job'.")
    scenario: dict[str, Any] | None = Field(None, description="The normalised scenario.")
    grid_cells: int | None = None
    sync_ok: bool | None = Field(None, description="Small enough for POST /api/plan.")


class GridPublic(BaseModel):
    """Node grid: value[iy][ix] sits at (x0 + ix*resolution, y0 + iy*resolution); row 0 is
    the bottom (smallest y)."""

    x0: float
    y0: float
    resolution: float
    shape: list[int] = Field(description="[ny, nx]")


class ArrayPublic(BaseModel):
    shape: list[int]
    values: list[list[float | None]]


class FieldsPublic(BaseModel):
    scenario: str
    t: float
    d_clip: float
    grid: GridPublic
    arrival_time: ArrayPublic = Field(description="Arrival time T in metres (FMM distance).")
    barrier: ArrayPublic = Field(description="Barrier h (dimensionless, 0 on obstacles).")
    known: ArrayPublic = Field(description="1 where the planner knows of an obstacle.")


class Progress(BaseModel):
    done: int
    total: int
    queued: int
    running: int
    succeeded: int
    failed: int
    cancelled: int


class RunPublic(BaseModel):
    index: int
    status: RunStatus
    planner: str
    params: dict[str, Any]
    seed: int
    attempts: int
    error: str | None = None
    note: str | None = None
    metrics: MetricsPublic | None = None
    started_at: datetime | None = None
    finished_at: datetime | None = None


class RunDetail(RunPublic):
    scenario: dict[str, Any]
    trajectory: TrajectoryPublic | None = Field(
        None, description="Samples offset .. offset + limit of the trajectory (a page).")
    trajectory_page: TrajectoryPage | None = None


class JobLinks(BaseModel):
    self: str
    results: str
    csv: str


class JobPublic(BaseModel):
    id: str
    label: str | None = None
    status: JobStatus
    progress: Progress
    error: str | None = None
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    links: JobLinks
    results: list[RunPublic] | None = Field(
        None, description="Each run's metrics, once the job has ended.")


class JobPage(BaseModel):
    items: list[JobPublic]
    total: int
    limit: int
    offset: int
    next: str | None = Field(None, description="URL of the next page, if any.")


class JobResults(BaseModel):
    job_id: str
    status: JobStatus
    complete: bool = Field(description="False while runs are still queued or running.")
    runs: list[RunPublic]


class StoreHealth(BaseModel):
    state: Literal["ok", "damaged"]
    detail: str | None = Field(None, description="What is wrong and what to do.")
    schema_version: int
    notes: list[str] = Field(default_factory=list, description="Said at start: a store "
                             "that rolled back commits, or a fresh store in place of one "
                             "that held jobs.")


class Health(BaseModel):
    status: Literal["ok", "degraded"] = Field(description="'degraded' when the job store "
                                              "is damaged (jobs cannot be read or written).")
    version: str
    executor: dict[str, Any]
    runs_in_flight: int
    store: StoreHealth


class PlannerPublic(BaseModel):
    name: str
    params: dict[str, Any] = Field(description="Parameter names and their defaults.")


class PlannerList(BaseModel):
    items: list[PlannerPublic]


class LimitsPublic(BaseModel):
    model_config = ConfigDict(extra="allow")
