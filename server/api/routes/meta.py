"""Health, the planners available now, and the limits in force."""

from __future__ import annotations

import dataclasses

from fastapi import APIRouter

from planner.planners.base import available, planner_class
from server.api.deps import RunnerDep, SettingsDep, StoreDep
from server.api.middleware import CheckedRoute
from server.api.models import Health, LimitsPublic, PlannerList, PlannerPublic, StoreHealth
from server.api.problems import responses
from server.jobs.store import SCHEMA_VERSION
from server.jobs.worker import clean

router = APIRouter(prefix="/api", tags=["meta"], responses=responses(422),
                   route_class=CheckedRoute)


@router.get("/health", response_model=Health, summary="Is the server up, and on what")
def health(runner: RunnerDep, store: StoreDep) -> Health:
    """No file paths here: the data folder is the operator's business, not a client's."""
    from planner import __version__

    damaged = store.state != "ok"
    detail = (f"{store.state.removeprefix('damaged: ')}; stop the server, move "
              f"{store.path.name} aside and start again with --fresh-store, or restore a "
              "backup"
              if damaged else None)
    return Health(status="degraded" if damaged else "ok", version=__version__,
                  executor=runner.executor.describe(), runs_in_flight=runner.in_flight,
                  store=StoreHealth(state="damaged" if damaged else "ok", detail=detail,
                                    schema_version=SCHEMA_VERSION, notes=store.notes))


@router.get("/planners", response_model=PlannerList,
            summary="The planners this server has, with their parameter defaults")
def planners() -> PlannerList:
    items = []
    for name in available():
        cls = planner_class(name)
        params = {}
        for f in dataclasses.fields(cls.Params):
            if f.default is not dataclasses.MISSING:
                params[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                params[f.name] = f.default_factory()
        items.append(PlannerPublic(name=name, params=clean(params)))
    return PlannerList(items=items)


@router.get("/limits", response_model=LimitsPublic, summary="The size limits in force")
def limits(settings: SettingsDep) -> LimitsPublic:
    keep = {k: v for k, v in settings.model_dump().items()
            if k.startswith(("max_", "plan_", "fields_", "run_", "page_"))}
    return LimitsPublic(**keep)
