"""POST /api/plan: one bounded run, answered synchronously."""

from __future__ import annotations

import asyncio
import concurrent.futures as cf

from fastapi import APIRouter

from server.api.deps import RunnerDep, SettingsDep
from server.api.middleware import CheckedRoute
from server.api.models import PlanPublic
from server.api.problems import ProblemError, responses
from server.api.validation import ValidScenario
from server.jobs.worker import execute_run

router = APIRouter(prefix="/api", tags=["plan"], responses=responses(422),
                   route_class=CheckedRoute)

@router.post("/plan", response_model=PlanPublic, responses=responses(400, 413, 422, 500, 503, 504),
             summary="Run one scenario now and return its metrics and trajectory")
async def plan(scenario: ValidScenario, settings: SettingsDep, runner: RunnerDep) -> PlanPublic:
    """The scenario's own planner and parameters are used (`planner.name`,
    `planner.params`). Runs bigger than the synchronous bounds get 413 and should be
    submitted as a job."""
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
