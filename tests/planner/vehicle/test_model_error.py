"""simulation.model_error: the plant's Table 2 terms scaled, the planner and tracker
nominal; the runs still reach the goal, and the plant really differs."""

import pytest

from planner.contract.scenario import ScenarioError, load_scenario
from planner.sim.simulation import Simulation, run
from planner.vehicle.dynamics import Dynamics


def _with_error(name, mass, damping):
    sc = load_scenario(name)
    sim = {**sc.simulation.model_dump(), "model_error": {"mass": mass, "damping": damping}}
    return sc.with_changes(simulation=sim)


def test_model_error_scales_the_plant_only():
    sim = Simulation(_with_error("moving-obstacles", 1.3, 0.7))
    nominal = Dynamics()
    assert sim.plant.dyn.m == pytest.approx(1.3 * nominal.m)
    assert sim.plant.dyn.Nr_dot == pytest.approx(1.3 * nominal.Nr_dot)
    assert sim.plant.dyn.Xuu == pytest.approx(0.7 * nominal.Xuu)
    assert sim.plant.dyn.Nrr == pytest.approx(0.7 * nominal.Nrr)
    assert sim.plant.tracker.dyn == nominal
    assert Simulation(load_scenario("moving-obstacles")).plant.dyn == nominal


@pytest.mark.parametrize(("mass", "damping"), [(0.7, 0.7), (1.3, 1.3), (1.3, 0.7)])
def test_model_error_still_reaches_without_collision_and_changes_the_trajectory(mass, damping):
    base = run(load_scenario("moving-obstacles"))
    res = run(_with_error("moving-obstacles", mass, damping))
    assert res.metrics.reached and not res.metrics.collided
    assert res.trajectory.x != base.trajectory.x  # the plant really differs


@pytest.mark.parametrize("bad", [0.0, -1.0, "heavy"])
def test_bad_model_error_is_refused_by_name(bad):
    with pytest.raises(ScenarioError, match="model_error.mass"):
        _with_error("convergence", bad, 1.0)
