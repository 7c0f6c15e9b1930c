"""Scenario validation in the REST layer, in one place.

The library's model (`planner.contract.scenario.Scenario`) has already checked the file contract
and the planner's parameters by the time a route sees a scenario; what is left is the
server's own size limits, which depend on what the scenario is for:

- "job": a run of a job (AUV_MAX_GRID_CELLS, obstacles, vertices, simulated time);
- "plan": POST /api/plan, the job limits and the synchronous bounds (413 beyond those);
- "fields": GET/POST /api/fields, the world's size only (AUV_FIELDS_MAX_GRID_CELLS);
- "validate": the job limits as errors, the synchronous bounds as notes.

`ValidScenario` (a FastAPI dependency) gives a route `checks`, bound to the settings:
`checks.require(sc, prefix, purpose)` raises the problem, `checks.errors(...)` lists it.
Every error names the full path of its field in the request (`runs[0].map.resolution`).
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import Body, Depends

from planner.contract.scenario import Scenario
from server.api.bodies import CHECKED
from server.api.deps import SettingsDep
from server.api.limits import grid_cells, size_errors
from server.api.problems import FieldError, ProblemError, join_field
from server.settings import Settings

Purpose = Literal["job", "plan", "fields", "validate"]

EXAMPLE = {
    "format": 1, "name": "tiny",
    "map": {"width": 20, "height": 20, "resolution": 1.0},
    "start": {"x": 2, "y": 2, "heading": 0.785}, "goal": {"x": 17, "y": 17, "tolerance": 1.0},
    "obstacles": [{"kind": "circle", "center": [10, 10], "radius": 2.0}],
    "simulation": {"max_time": 30},
}


def sync_errors(sc: Scenario, settings: Settings, prefix: str = "") -> list[FieldError]:
    """Bounds of what POST /api/plan runs synchronously (bigger: submit a job)."""
    errs = []
    cells = grid_cells(sc)
    if cells > settings.plan_max_grid_cells:
        errs.append(FieldError(field=join_field(prefix, "map.resolution"), message=(
            f"{cells} grid nodes is more than POST /api/plan runs synchronously "
            f"({settings.plan_max_grid_cells}, AUV_PLAN_MAX_GRID_CELLS); submit it as a "
            "job: POST /api/jobs with {\"runs\": [<this scenario>]}")))
    if sc.simulation.max_time > settings.plan_max_sim_time:
        errs.append(FieldError(field=join_field(prefix, "simulation.max_time"), message=(
            f"{sc.simulation.max_time:g} s of simulated time is more than POST /api/plan runs "
            f"synchronously ({settings.plan_max_sim_time:g} s, AUV_PLAN_MAX_SIM_TIME); submit "
            "it as a job: POST /api/jobs with {\"runs\": [<this scenario>]}")))
    return errs


def _summary(errors: list[FieldError]) -> str:
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{errors[0].field}: {errors[0].message}{more}"


class ScenarioChecks:
    def __init__(self, settings: Settings):
        self.settings = settings

    def errors(self, sc: Scenario, prefix: str = "",
               purpose: Purpose = "job") -> tuple[list[FieldError], list[FieldError]]:
        """(limits broken: 422, bounds that need another endpoint: 413 or notes)."""
        s = self.settings
        if purpose == "fields":
            cells = grid_cells(sc)
            over = []
            if cells > s.fields_max_grid_cells:
                over.append(FieldError(field=join_field(prefix, "map.resolution"), message=(
                    f"{cells} grid nodes, more than the limit {s.fields_max_grid_cells} "
                    "(AUV_FIELDS_MAX_GRID_CELLS); use a coarser resolution")))
            # no run here: simulated time does not matter, only the size of the world
            errs = [e for e in size_errors(sc, s, prefix, max_cells=s.fields_max_grid_cells)
                    if not e.field.startswith(join_field(prefix, "simulation"))
                    and not e.field.endswith("map.resolution")]
            return errs, over
        errs = size_errors(sc, s, prefix)
        return errs, (sync_errors(sc, s, prefix) if purpose in ("plan", "validate") else [])

    def require(self, sc: Scenario, prefix: str = "", purpose: Purpose = "job") -> Scenario:
        errs, over = self.errors(sc, prefix, purpose)
        if purpose == "fields" and over:
            raise ProblemError(413, _summary(over), over)
        if errs:
            raise ProblemError(422, _summary(errs), errs)
        if over:
            raise ProblemError(413, _summary(over), over, type_="use-a-job")
        return sc


def scenario_checks(settings: SettingsDep) -> ScenarioChecks:
    return ScenarioChecks(settings)


Checks = Annotated[ScenarioChecks, Depends(scenario_checks)]


def _plan_scenario(scenario: Annotated[Scenario, Body(examples=[EXAMPLE]), CHECKED],
                   checks: Checks) -> Scenario:
    return checks.require(scenario, purpose="plan")


ValidScenario = Annotated[Scenario, Depends(_plan_scenario)]
"""The body of POST /api/plan: a scenario within the job limits and the sync bounds."""
