"""The compiled substeps (planner/vehicle/_kernel.py) against the Python reference
(`Plant.track_python`, planner/vehicle/plant.py): the same poses, speeds, path length,
tracker integrals and outcome to the bit, over still water, currents, model error and a
hull."""

import pytest

from planner.contract.scenario import load_scenario, parse_scenario
from planner.sim.simulation import Simulation
from tests.helpers.worlds import open_map


def _run(scenario, compiled: bool, steps: int | None = None) -> Simulation:
    sim = Simulation(scenario)
    if not compiled:
        sim.plant.use_python()  # the Python reference
    while not sim.done and (steps is None or sim.k < steps):
        sim.step()
    return sim


def _same(scenario, steps=None) -> Simulation:
    a, b = _run(scenario, True, steps), _run(scenario, False, steps)
    assert a.plant.compiled, "the compiled substeps were not used"
    assert a.trajectory.to_dict() == b.trajectory.to_dict()
    assert (a.status, a.path_length, a.t) == (b.status, b.path_length, b.t)
    assert (a.plant.tracker.iu, a.plant.tracker.ir) == (b.plant.tracker.iu, b.plant.tracker.ir)
    assert [r.clearance for r in a.records] == [r.clearance for r in b.records]
    return a


def test_compiled_substeps_equal_python_over_the_narrow_waterway_to_the_goal():
    sim = _same(load_scenario("narrow-waterway"))
    assert sim.status == "reached"


@pytest.mark.parametrize("current", [
    {"kind": "uniform", "velocity": [0.3, -0.2]},
    {"kind": "vortex", "center": [20, 18], "circulation": 6.0, "core_radius": 3.0},
])
def test_compiled_substeps_equal_python_drifting_with_a_current(current):
    sim = _same(parse_scenario(open_map(environment={"current": current})))
    assert sim.status == "reached"


def test_compiled_substeps_equal_python_with_model_error_and_a_hull():
    sc = open_map(simulation={"max_time": 120.0, "model_error": {"mass": 1.3, "damping": 0.7}},
                  vehicle={"radius": 0.5},
                  obstacles=[{"kind": "circle", "center": [20, 17], "radius": 4.0}])
    sim = _same(parse_scenario(sc))
    assert sim.status == "reached" and sim.plant.dyn.m != sim.plant.tracker.dyn.m


def test_compiled_substeps_equal_python_among_moving_obstacles():
    _same(load_scenario("moving-obstacles"), steps=250)


def test_a_sampled_current_keeps_the_python_substeps():
    grid = {"kind": "grid", "origin": [0, 0], "cell": 20.0,
            "u": [[0.1, 0.2, 0.1], [0.0, 0.1, 0.2]], "v": [[0.0, 0.1, 0.0], [0.1, 0.0, 0.1]]}
    sim = _run(parse_scenario(open_map(environment={"current": grid})), True, steps=5)
    assert not sim.plant.compiled and sim.k == 5 and sim.state.x > 5.0
