"""Turn a job request into its runs (the cartesian product of a sweep), checking every
run's planner, parameters and size before anything is queued."""

from __future__ import annotations

import hashlib
import itertools
import json
import math

from planner.planners.base import ParamError
from planner.scenario import Scenario
from server.bundled import UnknownScenario, bundled
from server.limits import check_planner, param_error, planner_param_names
from server.models import JobCreate
from server.problems import FieldError, ProblemError, split_error
from server.settings import Settings
from server.store import RunSpec
from server.validation import ScenarioChecks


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
    if len(runs) > settings.max_runs_per_job:
        raise _too_many(len(runs), settings, "runs")
    errors: list[FieldError] = []
    checks = ScenarioChecks(settings)
    names = {sc.planner.name for sc in runs}
    if len(names) > settings.max_planners:
        errors.append(FieldError(field="runs", message=f"{len(names)} planners, more than "
                                 f"the limit {settings.max_planners} (AUV_MAX_PLANNERS)"))
    out = []
    for i, sc in enumerate(runs):
        errors += checks.errors(sc, f"runs[{i}]")[0]  # planner params: checked by the model
        out.append(RunSpec(sc.model_dump(mode="json"), sc.planner.name, {},
                           sc.simulation.seed))
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    return out


def _sweep(body: JobCreate, settings: Settings) -> list[RunSpec]:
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
    sweep = body.sweep or {}
    seeds = body.seeds or [sc.simulation.seed]

    # Each planner sweeps the parameters it has, so one sweep can compare planners.
    axes: dict[str, list[str]] = {}
    for i, name in enumerate(planners):
        try:
            known = planner_param_names(name)
        except ParamError as exc:
            errors.append(split_error(str(exc).replace("planner.name: ", ""), f"planners[{i}]"))
            continue
        axes[name] = [k for k in sweep if k in known]
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    for key in sweep:
        if not any(key in keys for keys in axes.values()):
            errors.append(FieldError(field=f"sweep.{key}", message=f"no planner in {planners} "
                                     f"has a parameter '{key}'"))
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    total = sum(math.prod(len(sweep[k]) for k in keys) for keys in axes.values()) * len(seeds)
    if total > settings.max_runs_per_job:
        raise _too_many(total, settings, "sweep")

    out = []
    data = sc.model_dump(mode="json")  # one dict for every run: the store keeps it once
    for name in planners:
        keys = axes[name]
        base = dict(sc.planner.params) if name == sc.planner.name else {}
        for combo in itertools.product(*(sweep[k] for k in keys)):
            params = dict(zip(keys, combo, strict=True))
            try:
                check_planner(name, {**base, **params})
            except ParamError as exc:
                fe = param_error(exc, "scenario", sweep, name)
                if fe not in errors:
                    errors.append(fe)
                continue
            for seed in seeds:
                out.append(RunSpec(data, name, params, seed))
    if errors:
        raise ProblemError(422, _summary(errors), errors)
    return out


def _summary(errors: list[FieldError]) -> str:
    first = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{first.field}: {first.message}{more}"
