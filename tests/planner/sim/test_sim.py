"""The closed loop: bundled scenarios solved, determinism, moving obstacles, bounds."""

import math

import numpy as np
import pytest

from planner.contract.scenario import load_scenario, parse_scenario
from planner.sim.metrics import Metrics
from planner.sim.simulation import Simulation, run
from planner.vehicle.dynamics import Dynamics, VehicleState, VelocityTracker, integrate
from tests.helpers.worlds import open_map

CONTRACT_METRICS = {"reached", "collided", "min_clearance", "path_length", "travel_time",
                    "steps", "step_time_ms", "infeasible_steps", "planner"}


@pytest.mark.parametrize("name", ["convergence", "narrow-waterway", "moving-obstacles",
                                  "coastal"])
def test_bundled_scenario_is_reached_without_collision(bundled_runs, name):
    m = bundled_runs[name].metrics
    assert m.reached and not m.collided, m
    assert m.status == "reached"
    if name != "convergence":
        assert m.min_clearance > 0.2


def test_metrics_carry_the_contract_names(bundled_runs):
    d = bundled_runs["narrow-waterway"].metrics.to_dict()
    assert CONTRACT_METRICS <= set(d)
    assert set(d["step_time_ms"]) == {"median", "p95", "max"}
    assert d["planner"] == "mpc-fmcbf"


def test_field_update_ms_summarises_the_steps_that_rebuilt_fields(bundled_runs):
    res = bundled_runs["narrow-waterway"]  # local sonar: many field updates
    ms = [r.decision.field_ms for r in res.records if r.decision.field_updated]
    f = res.metrics.to_dict()["field_update_ms"]
    assert len(ms) == res.metrics.field_updates > 1
    assert set(f) == {"median", "p95", "max"}
    assert f["median"] == round(float(np.median(ms)), 4) and f["max"] == round(max(ms), 4)
    assert 0 < f["median"] <= f["p95"] <= f["max"]


def test_trajectory_follows_the_contract(bundled_runs):
    res = bundled_runs["coastal"]
    tr = res.trajectory.to_dict()
    n = len(tr["t"])
    assert all(len(v) == n for v in tr.values())
    sc = load_scenario("coastal")
    assert (tr["x"][0], tr["y"][0], tr["t"][0]) == (sc.start.x, sc.start.y, 0.0)
    assert n == res.metrics.steps + 1  # every planner step plus the final state
    assert math.hypot(tr["x"][-1] - sc.goal.x, tr["y"][-1] - sc.goal.y) <= sc.goal.tolerance
    assert tr["t"][-1] == pytest.approx(res.metrics.travel_time)


def test_min_clearance_is_the_exact_distance_to_true_geometry(bundled_runs):
    res = bundled_runs["narrow-waterway"]
    sim = Simulation(load_scenario("narrow-waterway"))
    xy = np.column_stack([res.trajectory.x, res.trajectory.y])
    d = sim.world.geometry.segment_distance(xy).min()
    # the metric follows every 0.01 s sub-step; the 0.1 s samples' chords differ a little
    assert res.metrics.min_clearance == pytest.approx(d, abs=0.02)


def test_same_scenario_twice_gives_the_identical_trajectory():
    sc = load_scenario("moving-obstacles")
    a = run(sc).trajectory.to_dict()
    b = run(sc).trajectory.to_dict()
    assert a == b


def _crossing(velocity, center, **kw):
    return parse_scenario(open_map(
        map={"width": 60.0, "height": 60.0, "resolution": 0.5},
        start={"x": 5.0, "y": 30.0, "heading": 0.0}, goal={"x": 55.0, "y": 30.0},
        obstacles=[{"kind": "circle", "center": center, "radius": 2.5,
                    "velocity": velocity}], **kw))


@pytest.mark.parametrize("mode", ["global", "local"])
def test_a_moving_obstacle_crossing_the_route_does_not_hit_the_vehicle(mode):
    # without avoidance the disc meets the vehicle near (30, 30) at about t = 13.5 s
    sc = _crossing([0.0, 0.9], [30.0, 17.8], sensing={"mode": mode, "sonar_range": 30.0})
    res = run(sc)
    assert res.metrics.reached and not res.metrics.collided
    t = np.array(res.trajectory.t)
    gap = np.hypot(np.array(res.trajectory.x) - 30.0,
                   np.array(res.trajectory.y) - (17.8 + 0.9 * t)) - 2.5
    assert gap.min() > 0.3
    assert res.metrics.min_clearance == pytest.approx(gap.min(), abs=0.05)


def test_the_route_was_really_threatened_by_the_crossing_obstacle():
    # the same world with the obstacle frozen away shows the straight route meets it
    sc = _crossing([0.0, 0.9], [30.0, 17.8])
    free = run(sc.with_changes(obstacles=[]))
    t = np.array(free.trajectory.t)
    gap = np.hypot(np.array(free.trajectory.x) - 30.0,
                   np.array(free.trajectory.y) - (17.8 + 0.9 * t)) - 2.5
    assert gap.min() < 0


def test_runs_stop_at_max_time_when_the_goal_cannot_be_reached():
    sc = parse_scenario(open_map(
        obstacles=[{"kind": "polygon", "points": [[0, 18], [40, 18], [40, 20], [0, 20]]}],
        simulation={"max_time": 15.0}))
    res = run(sc)
    m = res.metrics
    assert m.status == "timeout" and not m.reached and not m.collided
    assert m.travel_time == pytest.approx(15.0)
    assert m.steps == 150


def test_local_sonar_reveals_only_what_is_in_range():
    sim = Simulation(load_scenario("narrow-waterway"))
    sim.step()
    known = sim.sonar.known.occ
    g = sim.world.grid
    X, Y = g.mesh()
    d = np.hypot(X - 3.0, Y - 2.0)
    assert known.any()
    assert not known[d > 30.0 + 1e-9].any()
    assert (known == (sim.world.raster.occ & (d <= 30.0))).all()


def test_known_map_is_every_blocked_node_ever_in_range_at_every_scan():
    """The sonar checks only the rows within range of the vehicle; over a whole run the
    known map stays exactly the blocked nodes within 30 m of some scan position."""
    sim = Simulation(load_scenario("narrow-waterway"))
    X, Y = sim.world.grid.mesh()
    ever = np.zeros(X.shape, bool)
    scans = 0
    while not sim.done:
        s, t = sim.state, sim.t
        due = t >= sim.sonar._next_scan - 1e-9
        sim.step()
        if due:
            ever |= np.hypot(X - s.x, Y - s.y) <= 30.0
            scans += 1
            assert (sim.sonar.known.occ == (sim.world.raster.occ & ever)).all(), t
    assert scans > 100 and sim.status == "reached"


def test_tracker_follows_a_velocity_reference():
    dyn = Dynamics()
    pid = VelocityTracker(dyn)
    s = VehicleState(0, 0, 0)
    for _ in range(300):  # 3 s at 0.01 s
        fx, tz = pid(1.5, 0.3, s.u, s.r, 0.01)
        assert dyn.fx_min <= fx <= dyn.fx_max and abs(tz) <= dyn.tz_max
        s = integrate(s, fx, tz, dyn, 0.01)
    assert s.u == pytest.approx(1.5, abs=0.02)
    assert s.r == pytest.approx(0.3, abs=0.01)


def test_live_edits_take_effect_at_the_next_step():
    sim = Simulation(load_scenario("moving-obstacles"))
    for _ in range(20):
        sim.step()
    sim.set_params({"gamma": 0.15})
    assert sim.planner.params.gamma == 0.15
    pose = (sim.state.x, sim.state.y)
    sc = sim.scenario
    sim.set_scenario(sc.with_changes(goal={"x": 90.0, "y": 20.0, "tolerance": 1.0}))
    assert (sim.state.x, sim.state.y) == pose and sim.t == pytest.approx(2.0)
    res = sim.run()
    assert res.metrics.reached
    assert math.hypot(sim.state.x - 90, sim.state.y - 20) <= 1.0


def test_metrics_type():
    assert {f for f in Metrics.__dataclass_fields__} >= CONTRACT_METRICS


def test_bundled_movers_would_hit_a_vehicle_that_ignored_them(bundled_runs):
    sc = load_scenario("moving-obstacles")
    static = [o.model_dump(mode="json") for o in sc.obstacles if not getattr(o, "velocity", None)]
    blind = run(sc.with_changes(obstacles=static)).trajectory
    seen = bundled_runs["moving-obstacles"].trajectory
    for o in sc.obstacles:
        if getattr(o, "velocity", None):
            def gap(tr, o=o):
                t = np.array(tr.t)
                return (np.hypot(np.array(tr.x) - (o.center[0] + o.velocity[0] * t),
                                 np.array(tr.y) - (o.center[1] + o.velocity[1] * t))
                        - o.radius).min()
            assert gap(blind) < 0  # the route it takes without them runs into each one
            assert gap(seen) > 0.5  # avoided with room to spare


def test_field_snapshot_has_no_side_effect_on_the_run():
    sc = load_scenario("moving-obstacles")
    a, b = Simulation(sc), Simulation(sc)
    for _ in range(12):
        a.step()
        b.step()
        snap = b.field_snapshot()  # the live view asks for fields between steps
    assert snap.barrier.shape == snap.arrival_time.shape == b.world.grid.shape
    assert snap.barrier.min() < 0 < snap.barrier.max() <= 1
    a.run()
    b.run()
    assert a.trajectory.to_dict() == b.trajectory.to_dict()
