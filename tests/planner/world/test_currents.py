"""Water currents: the field values, the plant's drift, the MPC's current-aware
prediction and the closed loop."""

import math

import numpy as np
import pytest

from planner.contract.scenario import parse_scenario
from planner.sim.simulation import Simulation
from planner.vehicle.dynamics import rollout
from planner.world.currents import make_current
from tests.helpers.worlds import open_map


def current_of(**spec):
    return make_current(parse_scenario(open_map(environment={"current": spec}))
                        .environment.current)


def test_uniform_current_is_the_same_everywhere():
    c = current_of(kind="uniform", velocity=[0.2, -0.1])
    vx, vy = c.velocity(np.array([0.0, 30.0]), np.array([5.0, 12.0]))
    assert vx.tolist() == [0.2, 0.2] and vy.tolist() == [-0.1, -0.1]


def test_rankine_vortex_rotates_solidly_in_the_core_and_decays_as_one_over_r():
    gamma, a = 2 * math.pi, 2.0
    c = current_of(kind="vortex", center=[20, 20], circulation=gamma, core_radius=a)
    r = np.array([0.5, 1.0, 2.0, 4.0, 8.0])
    vx, vy = c.velocity(20 + r, np.full(5, 20.0))
    assert np.allclose(vx, 0.0)
    expected = np.where(r < a, gamma * r / (2 * math.pi * a * a), gamma / (2 * math.pi * r))
    assert np.allclose(vy, expected)  # counter-clockwise: +y on the +x side
    vx, vy = c.velocity(np.array([20.0]), np.array([24.0]))  # above the centre: -x
    assert vx[0] == pytest.approx(-0.25) and vy[0] == pytest.approx(0.0)


def test_grid_current_is_bilinear_with_the_first_row_on_top():
    c = current_of(kind="grid", origin=[0, 0], cell=10.0,
                   u=[[1.0, 2.0], [3.0, 4.0]], v=[[0.0, 0.0], [0.0, 1.0]])
    vx, vy = c.velocity(np.array([0.0, 10.0, 0.0, 5.0, 5.0, 99.0]),
                        np.array([0.0, 0.0, 10.0, 5.0, 0.0, 99.0]))
    assert vx.tolist() == [3.0, 4.0, 1.0, 2.5, 3.5, 2.0]  # beyond the samples: the edge
    assert vy.tolist() == [0.0, 1.0, 0.0, 0.25, 0.5, 0.0]


def _first_step(current, aware=False):
    sc = parse_scenario(open_map(environment={"current": current}))
    sim = Simulation(sc, params={"current_aware": aware})
    rec = sim.step()
    return sim, rec


def test_the_plant_drifts_with_the_current():
    still, _ = _first_step(None)
    sim, rec = _first_step({"kind": "uniform", "velocity": [0.3, -0.2]})
    assert rec.decision.u == still.records[0].decision.u  # the naive planner: same command
    assert sim.state.x - still.state.x == pytest.approx(0.3 * 0.1, abs=1e-9)
    assert sim.state.y - still.state.y == pytest.approx(-0.2 * 0.1, abs=1e-9)
    assert sim.state.u == still.state.u  # body velocity is relative to the water


def test_the_current_aware_prediction_adds_the_current_at_every_step():
    sim, rec = _first_step({"kind": "uniform", "velocity": [0.0, 0.5]}, aware=True)
    d = rec.decision
    p = sim.planner.params
    X, Y, _ = rollout(5.0, 5.0, 0.0, np.array([d.u]), np.array([d.r]), p.dt, p.horizon)
    drift = 0.5 * p.dt * np.arange(p.horizon + 1)
    assert np.allclose(d.predicted[:, 0], X[0]) and np.allclose(d.predicted[:, 1], Y[0] + drift)
    naive = _first_step({"kind": "uniform", "velocity": [0.0, 0.5]})[1].decision
    assert np.allclose(naive.predicted[:, 1], rollout(5.0, 5.0, 0.0, np.array([naive.u]),
                       np.array([naive.r]), p.dt, p.horizon)[1][0])


WALLED = dict(
    map={"width": 60.0, "height": 40.0, "resolution": 0.5},
    start={"x": 5.0, "y": 20.0, "heading": 0.0},
    goal={"x": 55.0, "y": 20.0, "tolerance": 1.0},
    obstacles=[{"kind": "polygon", "points": [[0, 12], [60, 12], [60, 14], [0, 14]]},
               {"kind": "polygon", "points": [[0, 26], [60, 26], [60, 28], [0, 28]]}],
    simulation={"max_time": 100.0},
)


def test_a_cross_current_in_a_channel_costs_the_naive_planner_clearance():
    """A 12 m channel with 0.4 m/s pushing toward its wall: the current-aware MPC
    reaches the goal; the naive one drifts closer to the wall (measured: 2.49 m and
    2.11 m of clearance)."""
    sc = parse_scenario(open_map(**WALLED, environment={
        "current": {"kind": "uniform", "velocity": [0.0, -0.4]}}))
    aware = Simulation(sc).run().metrics
    assert aware.reached and not aware.collided, aware
    naive = Simulation(sc, params={"current_aware": False}).run().metrics
    assert naive.collided or naive.min_clearance < aware.min_clearance, (naive, aware)


def test_the_inside_one_step_view_weighs_what_the_next_step_weighs_in_a_current():
    """The live view's candidates (server.session.live_run.candidates) are built from the run's
    own observation, current included: its chosen rollout is the next step's
    prediction, drift and all."""
    from server.session.live_run import candidates

    sc = parse_scenario(open_map(
        environment={"current": {"kind": "uniform", "velocity": [0.0, 0.5]}},
        obstacles=[{"kind": "circle", "center": [9.0, 6.5], "radius": 1.0}]))
    sim = Simulation(sc, params={"current_aware": True})
    for _ in range(5):
        sim.step()
    c = candidates(sim)
    d = sim.step().decision
    k = c["chosen"]
    assert (c["u"][k], c["r"][k]) == (d.u, d.r)
    assert np.allclose(c["x"][k], d.predicted[:, 0]) and np.allclose(c["y"][k], d.predicted[:, 1])
    p = sim.planner.params
    still = rollout(*d.predicted[0, :3], np.array([d.u]), np.array([d.r]), p.dt, p.horizon)
    assert d.predicted[-1, 1] - still[1][0, -1] == pytest.approx(0.5 * p.dt * p.horizon)
