"""auv-sandbox planner library: MPC-FMCBF on fast-marching fields (Tian & Chen, 2025).

Pure numpy / scikit-fmm / casadi; knows nothing of the web. The names a notebook needs
are here (docs/library.md), each imported on first use (PEP 562), so `import planner`
and the command line's startup stay light:

    import planner
    sc = planner.load_scenario("narrow-waterway")      # a bundled name or a file
    result = planner.run(sc)                            # to the goal, a collision or max_time
    result.metrics.status, result.metrics.min_clearance
    planner.available()                                 # the registered planners
    snap = planner.Simulation(sc).field_snapshot()      # T_C and h of the known map
"""

from __future__ import annotations

import importlib as _importlib
from typing import Any as _Any

__version__ = "0.1.0"

# name -> the module that holds it (one place each; nothing is imported until asked for)
_EXPORTS = {
    # the scenario contract
    "Scenario": "planner.contract.scenario",
    "ScenarioError": "planner.contract.scenario",
    "load_scenario": "planner.contract.scenario",
    "loads_scenario": "planner.contract.scenario",
    "parse_scenario": "planner.contract.scenario",
    "dumps_scenario": "planner.contract.scenario",
    "save_scenario": "planner.contract.scenario",
    "bundled_names": "planner.contract.scenario",
    "json_schema": "planner.contract.scenario",
    # running it
    "Simulation": "planner.sim.simulation",
    "RunResult": "planner.sim.simulation",
    "FieldSnapshot": "planner.sim.simulation",
    "World": "planner.sim.simulation",
    "run": "planner.sim.simulation",
    "Metrics": "planner.sim.metrics",
    "RunTask": "planner.sim.run",
    "run_to_end": "planner.sim.run",
    "run_tasks": "planner.sim.run",
    "sweep": "planner.sim.run",
    # the planner registry
    "available": "planner.planners.base",
    "planner_class": "planner.planners.base",
    "make_planner": "planner.planners.base",
    "register": "planner.planners.base",
    "params_schema": "planner.planners.base",
    "parse_params": "planner.planners.base",
    "ParamError": "planner.planners.base",
    "WorldSpec": "planner.planners.base",
    "Observation": "planner.planners.base",
    "Decision": "planner.planners.base",
    # the fields
    "Grid": "planner.world.grid",
    "seed_phi": "planner.world.grid",
    "arrival_time": "planner.fields.arrival_time",
    "fmm_static_barrier": "planner.fields.barrier",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> _Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
