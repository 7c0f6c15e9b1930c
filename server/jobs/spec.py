"""Turn a job request into its runs (the cartesian product of a sweep, expanded by the
library's one expander, planner/sim/run.py `sweep`), checking every run's planner,
parameters and size before anything is queued."""

from __future__ import annotations

import hashlib
import json

from planner.contract.scenario import Scenario
from planner.sim.run import SweepError, sweep
from server.api.bundled import UnknownScenario, bundled
from server.api.models import JobCreate
from server.api.problems import FieldError, ProblemError, join_field
from server.api.validation import ScenarioChecks
from server.jobs.store import RunSpec
from server.settings import Settings


def body_hash(body: JobCreate) -> str:
    text = json.dumps(body.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _resolve(scenario: Scenario | str) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    try:
        return bundled(scenario)
    except UnknownScenario as exc:
        raise ProblemError(422, f"scenario: {exc}",
                           [FieldError(field="scenario", message=str(exc))]) from None


def expand(body: JobCreate, settings: Settings) -> list[RunSpec]:
    """The runs of a job, in order. Raises ProblemError (413 or 422) naming the field."""
    if body.runs is not None:
        return _explicit(body.runs, settings)
    return _sweep(body, settings)


def _too_many(n: int, settings: Settings, field: str) -> ProblemError:
    return ProblemError(
        422, f"{field}: the job has {n} runs, more than the limit "
        f"{settings.max_runs_per_job} (AUV_MAX_RUNS_PER_JOB); split it into several jobs",
        [FieldError(field=field, message=f"{n} runs, more than {settings.max_runs_per_job}")],
        type_="too-many-runs")


def _explicit(runs: list[Scenario], settings: Settings) -> list[RunSpec]:
    """Each scenario as it is (the model has checked its planner and parameters)."""
    if len(runs) > settings.max_runs_per_job:
        raise _too_many(len(runs), settings, "runs")
    errors: list[FieldError] = []
    checks = ScenarioChecks(settings)
    names = {sc.planner.name for sc in runs}
    if len(names) > settings.max_planners:
        errors.append(FieldError(field="runs", message=f"{len(names)} planners, more than "
                                 f"the limit {settings.max_planners} (AUV_MAX_PLANNERS)"))
    for i, sc in enumerate(runs):
        errors += checks.errors(sc, f"runs[{i}]")[0]  # planner params: checked by the model
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    return [RunSpec(sc.model_dump(mode="json"), sc.planner.name, {}, sc.simulation.seed)
            for sc in runs]


def _sweep(body: JobCreate, settings: Settings) -> list[RunSpec]:
    """The library's sweep expander (planner/sim/run.py `sweep`) on the request's world."""
    sc = _resolve(body.scenario)  # type: ignore[arg-type]
    errors = ScenarioChecks(settings).errors(sc, "scenario")[0]
    planners = body.planners or [sc.planner.name]
    if len(set(planners)) > settings.max_planners:
        errors.append(FieldError(field="planners", message=f"{len(set(planners))} planners, "
                                 f"more than the limit {settings.max_planners} "
                                 "(AUV_MAX_PLANNERS)"))
    if len(set(planners)) != len(planners):
        errors.append(FieldError(field="planners", message="a planner is listed twice"))
    if len(set(body.seeds or [])) != len(body.seeds or []):
        errors.append(FieldError(field="seeds", message="a seed is listed twice"))
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    seeds = body.seeds or [sc.simulation.seed]
    try:
        tasks = sweep([sc], planners, body.sweep or {},
                      max_runs=max(1, settings.max_runs_per_job // len(seeds)))
    except SweepError as exc:
        if exc.runs is not None:
            raise _too_many(exc.runs * len(seeds), settings, "sweep") from None
        fes = [FieldError(field=f if f.startswith(("sweep", "planners")) else
                          join_field("scenario", f), message=m) for f, m in exc.errors]
        raise ProblemError(422, _summary(fes), fes) from None
    if len(tasks) * len(seeds) > settings.max_runs_per_job:
        raise _too_many(len(tasks) * len(seeds), settings, "sweep")
    # one dict per distinct scenario, decoded once and shared by its runs: the store
    # keeps it once (setdefault's default was decoded again for every seed: 1,000 seeds of
    # a 1.9 MB scenario took 4.1 s)
    worlds: dict[str, dict] = {}
    for t in tasks:
        if t.scenario_json not in worlds:
            worlds[t.scenario_json] = json.loads(t.scenario_json)
    return [RunSpec(worlds[t.scenario_json], t.planner, dict(t.params), seed)
            for t in tasks for seed in seeds]


def _summary(errors: list[FieldError]) -> str:
    first = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{first.field}: {first.message}{more}"
