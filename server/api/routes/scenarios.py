"""The bundled scenarios and scenario validation."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Path

from planner.contract.scenario import Scenario, ScenarioError, bundled_names, parse_scenario
from server.api.bundled import UnknownScenario, bundled
from server.api.limits import grid_cells
from server.api.middleware import CheckedRoute
from server.api.models import MapPublic, ScenarioList, ScenarioSummary, ValidationPublic
from server.api.problems import MAX_REPORTED, FieldError, ProblemError, responses, split_error
from server.api.validation import EXAMPLE, Checks

router = APIRouter(prefix="/api/scenarios", tags=["scenarios"], responses=responses(422),
                   route_class=CheckedRoute)


def summary(name: str, sc: Scenario) -> ScenarioSummary:
    return ScenarioSummary(
        name=name, description=sc.description,
        map=MapPublic(width=sc.map.width, height=sc.map.height,
                      resolution=sc.map.resolution),
        obstacles=len(sc.obstacles), sensing=sc.sensing.mode, planner=sc.planner.name,
        href=f"/api/scenarios/{name}")


@router.get("", response_model=ScenarioList, summary="List the bundled scenarios")
def list_scenarios() -> ScenarioList:
    return ScenarioList(items=[summary(n, bundled(n)) for n in bundled_names()])


@router.get("/{name}", response_model=Scenario, responses=responses(404),
            summary="One bundled scenario, as a scenario file")
def get_scenario(name: Annotated[str, Path(max_length=200)]) -> Scenario:
    try:
        return bundled(name)
    except UnknownScenario as exc:
        raise ProblemError(404, str(exc), [FieldError(field="name", message=str(exc))]) \
            from None


@router.post("/validate", response_model=ValidationPublic, responses=responses(400, 413, 422),
             summary="Check a scenario against the file contract and the server's limits")
def validate(checks: Checks,
             scenario: Annotated[Any, Body(description="Any JSON value; a scenario object "
                                           "is expected.", examples=[EXAMPLE])]
             ) -> ValidationPublic:
    """Answers 200 with `valid` and the field-level `errors`; a bad scenario is the
    result, not an error of this request."""
    try:
        sc = parse_scenario(scenario)
    except ScenarioError as exc:
        return ValidationPublic(valid=False, error_count=len(exc.errors),
                                errors=[split_error(e) for e in exc.errors[:MAX_REPORTED]])
    except Exception as exc:  # the library's geometry can fail on absurd numbers
        return ValidationPublic(valid=False, errors=[FieldError(
            field="obstacles", message=f"the obstacle geometry cannot be built: {exc}")])
    errors, over = checks.errors(sc, purpose="validate")
    notes = [f"{e.field}: {e.message}" for e in over] if not errors else []
    return ValidationPublic(valid=not errors, errors=errors[:MAX_REPORTED],
                            error_count=len(errors), notes=notes,
                            scenario=sc.model_dump(mode="json"), grid_cells=grid_cells(sc),
                            sync_ok=not errors and not notes)
