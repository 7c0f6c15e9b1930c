"""The API's size limits (from Settings) and the planner checks done before a run starts.

The library caps what is computable at all; these caps keep one request from taking the
server: grid nodes, obstacles, vertices (polygon points plus raster cells), simulated
time, and for jobs the number of planners and runs.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Sequence
from typing import Any

from planner.contract.scenario import PolygonObstacle, RasterObstacle, Scenario
from planner.planners.base import ParamError, parse_params, planner_class
from server.api.problems import FieldError, join_field, split_error
from server.jobs.store import RunSpec
from server.settings import Settings

_PARAM_MSG = re.compile(r"^planner\.params\.([A-Za-z_]\w*): (.*)$", re.S)


def grid_cells(sc: Scenario) -> int:
    ny, nx = sc.map.shape
    return ny * nx * (sc.map.depth.layers if sc.map.depth is not None else 1)  # 3D: layers


def vertices(sc: Scenario) -> int:
    n = 0
    for ob in sc.obstacles:
        if isinstance(ob, PolygonObstacle):
            n += len(ob.points)
        elif isinstance(ob, RasterObstacle):
            n += len(ob.rows) * len(ob.rows[0])
    return n


def size_errors(sc: Scenario, settings: Settings, prefix: str = "", *,
                max_cells: int | None = None, max_time: float | None = None) -> list[FieldError]:
    """Limits broken by one scenario, each naming its field."""
    errs = []
    cells_cap = max_cells or settings.max_grid_cells
    cells = grid_cells(sc)
    if cells > cells_cap:
        errs.append(FieldError(
            field=join_field(prefix, "map.resolution"),
            message=f"the grid has {cells} nodes, more than the limit {cells_cap} "
                    "(AUV_MAX_GRID_CELLS); use a coarser resolution or a smaller map"))
    if len(sc.obstacles) > settings.max_obstacles:
        errs.append(FieldError(
            field=join_field(prefix, "obstacles"),
            message=f"{len(sc.obstacles)} obstacles, more than the limit "
                    f"{settings.max_obstacles} (AUV_MAX_OBSTACLES)"))
    nv = vertices(sc)
    if nv > settings.max_vertices:
        errs.append(FieldError(
            field=join_field(prefix, "obstacles"),
            message=f"{nv} polygon vertices and raster cells, more than the limit "
                    f"{settings.max_vertices} (AUV_MAX_VERTICES)"))
    time_cap = max_time or settings.max_sim_time
    if sc.simulation.max_time > time_cap:
        errs.append(FieldError(
            field=join_field(prefix, "simulation.max_time"),
            message=f"{sc.simulation.max_time:g} s of simulated time, more than the limit "
                    f"{time_cap:g} s (AUV_MAX_SIM_TIME)"))
    steps = sc.simulation.max_time / sc.simulation.dt
    if steps > settings.max_sim_steps:
        errs.append(FieldError(
            field=join_field(prefix, "simulation.dt"),
            message=f"max_time / dt = {steps:.3g} dynamics steps, more than the limit "
                    f"{settings.max_sim_steps} (AUV_MAX_SIM_STEPS); use a larger dt"))
    return errs


def job_work(specs: Sequence[RunSpec], run_result_cap: int | None = None
             ) -> tuple[int, int, int]:
    """(scenario bytes, grid nodes, result bytes) summed over a job's runs; runs sharing
    one scenario object cost one encoding. A run's result is estimated from its
    `max_time / dt` (records.estimate_bytes), at most `run_result_cap`."""
    from planner.world.grid import node_shape
    from server.jobs.records import estimate_bytes

    seen: dict[int, tuple[int, int]] = {}
    results: dict[tuple[int, str, Any], int] = {}
    total_bytes = total_cells = total_results = 0
    for spec in specs:
        key = id(spec.scenario)
        if key not in seen:
            m = spec.scenario["map"]
            ny, nx = node_shape(m["width"], m["height"], m["resolution"])
            d = m.get("depth")  # a 3D world: every layer's nodes
            nz = int(round((d["top"] - d["bottom"]) / d["resolution"])) + 1 if d else 1
            size = len(json.dumps(spec.scenario, separators=(",", ":")).encode())
            seen[key] = (size, ny * nx * nz)
        size, cells = seen[key]
        step = control_step(spec)
        if (key, spec.planner, step) not in results:
            sim = spec.scenario["simulation"]
            result = estimate_bytes(sim["max_time"], step)
            if run_result_cap is not None:
                result = min(result, run_result_cap)
            results[(key, spec.planner, step)] = result
        total_bytes += size
        total_cells += cells
        total_results += results[(key, spec.planner, step)]
    return total_bytes, total_cells, total_results


def control_step(spec: RunSpec) -> float:
    """Simulated seconds between two trajectory samples of a run: its planner's `dt`
    rounded to whole dynamics steps (as the simulation does), at least simulation.dt."""
    sim_dt = spec.scenario["simulation"]["dt"]
    base = spec.scenario.get("planner", {})
    params = {**(base.get("params", {}) if base.get("name") == spec.planner else {}),
              **spec.params}
    dt = params.get("dt")
    if dt is None:
        defaults = {f.name: f.default for f in dataclasses.fields(
            planner_class(spec.planner).Params)}
        dt = defaults.get("dt", sim_dt)
    return max(1, round(float(dt) / sim_dt)) * sim_dt


def work_errors(specs: Sequence[RunSpec], settings: Settings, field: str) -> list[FieldError]:
    """The job's total work (runs x scenario size) against AUV_MAX_JOB_BYTES and
    AUV_MAX_JOB_CELLS, and what its results may store against AUV_MAX_JOB_RESULT_BYTES."""
    nbytes, cells, results = job_work(specs, settings.max_run_result_bytes)
    errs = []
    if nbytes > settings.max_job_bytes:
        errs.append(FieldError(field=field, message=(
            f"{len(specs)} runs x their scenarios = {nbytes / 1e6:.1f} MB of scenario data, "
            f"more than the limit {settings.max_job_bytes / 1e6:.1f} MB (AUV_MAX_JOB_BYTES); "
            "use fewer runs or seeds per job, or a smaller scenario (metadata, obstacles)")))
    if cells > settings.max_job_cells:
        errs.append(FieldError(field=field, message=(
            f"{len(specs)} runs x their grids = {cells} grid nodes, more than the limit "
            f"{settings.max_job_cells} (AUV_MAX_JOB_CELLS); use fewer runs or seeds per job, "
            "or a coarser resolution")))
    if results > settings.max_job_result_bytes:
        errs.append(FieldError(field=field, message=(
            f"{len(specs)} runs may store {results / 2**20:,.0f} MiB of results (a "
            "trajectory sample each planner step up to simulation.max_time, 48 bytes "
            f"each), more than the limit {settings.max_job_result_bytes / 2**20:,.0f} MiB "
            "(AUV_MAX_JOB_RESULT_BYTES); use fewer runs or seeds per job, a shorter "
            "simulation.max_time or a longer planner dt")))
    return errs


def param_error(exc: ParamError, prefix: str = "", sweep: dict[str, Any] | None = None,
                planner: str = "") -> FieldError:
    """A ParamError's message with its field placed in the request."""
    msg = str(exc)
    m = _PARAM_MSG.match(msg)
    if m and sweep is not None:
        name, text = m.groups()
        where = f"sweep.{name}" if name in sweep else join_field(prefix, f"planner.params.{name}")
        return FieldError(field=where, message=f"{text} (planner {planner})" if planner else text)
    if m:
        return FieldError(field=join_field(prefix, f"planner.params.{m.group(1)}"),
                          message=m.group(2))
    return split_error(msg, prefix)


def check_planner(name: str, params: dict[str, Any]) -> Any:
    """Resolve a planner and its parameters now, so a bad one fails the request, not the
    run. Raises ParamError."""
    cls = planner_class(name)
    return parse_params(cls.Params, params, name)
