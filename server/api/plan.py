"""POST /api/plan: one bounded run, answered synchronously."""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
from typing import Annotated

from fastapi import APIRouter, Body

from planner.planners.base import ParamError
from planner.scenario import Scenario
from server.deps import RunnerDep, SettingsDep
from server.limits import check_planner, grid_cells, param_error, size_errors
from server.middleware import CheckedRoute
from server.models import PlanPublic
from server.problems import FieldError, ProblemError, responses
from server.worker import execute_run

router = APIRouter(prefix="/api", tags=["plan"], responses=responses(422),
                   route_class=CheckedRoute)

EXAMPLE = {
    "format": 1, "name": "tiny",
    "map": {"width": 20, "height": 20, "resolution": 1.0},
    "start": {"x": 2, "y": 2, "heading": 0.785}, "goal": {"x": 17, "y": 17, "tolerance": 1.0},
    "obstacles": [{"kind": "circle", "center": [10, 10], "radius": 2.0}],
    "simulation": {"max_time": 30},
}


def sync_errors(sc: Scenario, settings) -> list[FieldError]:
    errs = []
    cells = grid_cells(sc)
    if cells > settings.plan_max_grid_cells:
        errs.append(FieldError(field="map.resolution", message=(
            f"{cells} grid nodes is more than POST /api/plan runs synchronously "
            f"({settings.plan_max_grid_cells}, AUV_PLAN_MAX_GRID_CELLS); submit it as a "
            "job: POST /api/jobs with {\"runs\": [<this scenario>]}")))
    if sc.simulation.max_time > settings.plan_max_sim_time:
        errs.append(FieldError(field="simulation.max_time", message=(
            f"{sc.simulation.max_time:g} s of simulated time is more than POST /api/plan runs "
            f"synchronously ({settings.plan_max_sim_time:g} s, AUV_PLAN_MAX_SIM_TIME); submit "
            "it as a job: POST /api/jobs with {\"runs\": [<this scenario>]}")))
    return errs


@router.post("/plan", response_model=PlanPublic, responses=responses(400, 413, 422, 500, 503, 504),
             summary="Run one scenario now and return its metrics and trajectory")
async def plan(scenario: Annotated[Scenario, Body(examples=[EXAMPLE])],
               settings: SettingsDep, runner: RunnerDep) -> PlanPublic:
    """The scenario's own planner and parameters are used (`planner.name`,
    `planner.params`). Runs bigger than the synchronous bounds get 413 and should be
    submitted as a job."""
    errors = size_errors(scenario, settings)
    if errors:
        raise ProblemError(422, f"{errors[0].field}: {errors[0].message}", errors)
    errors = sync_errors(scenario, settings)
    if errors:
        raise ProblemError(413, f"{errors[0].field}: {errors[0].message}", errors,
                           type_="use-a-job")
    try:
        check_planner(scenario.planner.name, dict(scenario.planner.params))
    except ParamError as exc:
        fe = param_error(exc)
        raise ProblemError(422, f"{fe.field}: {fe.message}", [fe]) from None
    payload = {"scenario": scenario.model_dump(mode="json"), "planner": None, "params": {}}
    future = runner.executor.submit(execute_run, payload)
    try:
        result = await asyncio.wait_for(asyncio.wrap_future(future),
                                        timeout=settings.plan_timeout_s)
    except (cf.process.BrokenProcessPool, cf.CancelledError) as exc:
        raise ProblemError(503, f"the worker running this plan was lost ({type(exc).__name__}); "
                           "retry the request", ["(run): worker lost"]) from None
    except TimeoutError:
        if not future.cancel():  # already on a worker: a process cannot be told to stop
            runner.abort(future)
        raise ProblemError(504, f"the run took longer than {settings.plan_timeout_s:g} s "
                           "(AUV_PLAN_TIMEOUT_S); submit it as a job: POST /api/jobs",
                           ["(run): timed out"], type_="use-a-job") from None
    if "error" in result:
        raise ProblemError(500, f"the run failed: {result['error']}", [f"(run): "
                           f"{result['error']}"], type_="run-failed")
    return PlanPublic(scenario=scenario.name, planner=result["metrics"]["planner"],
                      metrics=result["metrics"], trajectory=result["trajectory"])
