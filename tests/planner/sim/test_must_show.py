"""Issue 12's 'must show' runs: a cross current, noisy sonar and tracked movers on a
crossing world; a vortex on the bundled coast (with plant model error once
`simulation.model_error` is available)."""

import math

import pytest

from planner.contract.scenario import load_scenario
from planner.sensing.sonar import NOISE_MODERATE
from planner.sim.simulation import Simulation
from planner.worlds.generate import generate

NOISE = NOISE_MODERATE  # the robustness study's moderate sonar noise
C = 0.3 / math.sqrt(2)  # 0.3 m/s across the diagonal route (4.8, 4.8) -> (55.2, 55.2)


def crossing_world(seed=0):
    sc = generate("crossing", seed)
    return sc.with_changes(
        environment={"current": {"kind": "uniform", "velocity": [C, -C]}},
        sensing={**sc.sensing.model_dump(), "noise": NOISE, "track_movers": True})


@pytest.fixture(scope="module")
def crossing_runs():
    sc = crossing_world()
    return {aware: Simulation(sc, params={"current_aware": aware}).run().metrics
            for aware in (True, False)}


def test_cross_current_noisy_sonar_and_tracked_movers_reached_without_collision(
        crossing_runs):
    m = crossing_runs[True]
    assert m.reached and not m.collided, m
    assert m.mover_velocity_error is not None and m.mover_velocity_error["median"] < 0.05


def test_the_naive_planner_on_the_same_world_is_measured(crossing_runs):
    """Measured (docs/beyond.md): the naive planner also reaches on this seed, with less
    clearance and more time (1.04 m and 40.5 s against 1.72 m and 38.5 s): ignoring the
    current costs clearance and time, not the goal."""
    aware, naive = crossing_runs[True], crossing_runs[False]
    assert naive.status == "reached" and not naive.collided, naive
    assert naive.travel_time > aware.travel_time
    assert naive.min_clearance < aware.min_clearance - 0.3


def coast_vortex(**simulation):
    sc = load_scenario("coastal")
    return sc.with_changes(
        environment={"current": {"kind": "vortex", "center": [50.0, 50.0],
                                 "circulation": 30.0, "core_radius": 10.0}},
        simulation={**sc.simulation.model_dump(), **simulation})


@pytest.fixture(scope="module")
def vortex_runs():
    plain = Simulation(coast_vortex()).run()
    erred = Simulation(coast_vortex(model_error={"mass": 1.3, "damping": 0.7})).run()
    return plain, erred


def test_vortex_on_the_bundled_coast_reached_without_collision(vortex_runs):
    m = vortex_runs[0].metrics
    assert m.reached and not m.collided, m


def test_vortex_on_the_bundled_coast_with_model_error_reached_without_collision(vortex_runs):
    plain, erred = vortex_runs
    m = erred.metrics
    assert m.reached and not m.collided, m
    assert erred.trajectory.x != plain.trajectory.x  # the plant's model error was applied
