"""The vehicle hull (`vehicle.radius`): configuration-space fields, clearance and
collision measured from the hull."""

import dataclasses

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, load_scenario, parse_scenario
from planner.sim.simulation import Simulation, World
from tests.helpers.worlds import open_map


def test_hull_clearance_is_centre_clearance_minus_the_radius():
    sc = parse_scenario(open_map(obstacles=[{"kind": "circle", "center": [20, 20],
                                             "radius": 3.0}], vehicle={"radius": 0.5}))
    w = World.build(sc)
    point = dataclasses.replace(w, hull=0.0)
    xy = np.array([[10.0, 20.0], [15.0, 20.0]])
    t = np.zeros(2)
    c_hull, hit_hull = w.clearance(xy, t)
    c_point, hit_point = point.clearance(xy, t)
    assert c_point == pytest.approx(2.0)
    assert c_hull == pytest.approx(1.5)
    assert not hit_hull and not hit_point
    # 0.3 m from the edge: free for a point, a collision for a 0.5 m hull
    c, hit = w.clearance(np.array([[16.7, 20.0]]), np.zeros(1))
    assert hit and c == 0.0
    assert not point.clearance(np.array([[16.7, 20.0]]), np.zeros(1))[1]


def test_fields_are_built_on_obstacles_grown_by_the_hull():
    sc = parse_scenario(open_map(obstacles=[{"kind": "circle", "center": [20, 20],
                                             "radius": 3.0}], vehicle={"radius": 1.0}))
    w = World.build(sc)
    X, Y = w.grid.mesh()
    d = np.hypot(X - 20, Y - 20)
    clear = np.abs(d - 4.0) > 0.02  # polygonised circles: skip nodes on the boundary
    assert (w.cspace.occ == (d <= 4.0))[clear].all()
    assert (w.raster.occ == (d <= 3.0))[np.abs(d - 3.0) > 0.02].all()
    sim = Simulation(sc)
    sim.step()
    h = sim.planner.barrier.static_at(np.array([16.0, 17.0]), np.array([20.0, 20.0]))
    assert h[0] == pytest.approx(0.0, abs=0.02)  # the grown boundary, 4 m from the centre
    assert h[1] < 0  # inside the grown obstacle though 3 m out of the true one


def test_a_start_whose_hull_overlaps_an_obstacle_is_refused():
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(open_map(obstacles=[{"kind": "circle", "center": [7, 5],
                                            "radius": 1.8}], vehicle={"radius": 0.5}))
    assert exc.value.errors == ["start: the hull (vehicle.radius 0.5 m) overlaps obstacles[0]"]


LEAST_VIOLATION = {"name": "mpc-fmcbf", "params": {"fallback": "least-violation"}}


def half_metre(planner: dict | None = None):
    sc = load_scenario("moving-obstacles").with_changes(vehicle={"radius": 0.5})
    return sc if planner is None else sc.with_changes(planner=planner)


@pytest.fixture(scope="module")
def hull_run():
    """The 0.5 m hull with the default planner: it reaches (the max-clearance fallback; with
    the previous fallback it is cornered, test_the_least_violation_fallback_is_...)."""
    sim = Simulation(half_metre())
    return sim, sim.run()


def test_hull_clearance_of_a_run_is_its_centre_clearance_minus_half_a_metre(hull_run):
    sim, res = hull_run
    point = dataclasses.replace(sim.world, hull=0.0)  # the same trajectory, from its centre
    tr = res.trajectory
    xy, t = np.column_stack([tr.x, tr.y]), np.asarray(tr.t)
    c_hull, hit = sim.world.clearance(xy, t)
    c_centre, _ = point.clearance(xy, t)
    assert not hit and c_hull > 0
    assert c_hull == pytest.approx(c_centre - 0.5, abs=1e-9)
    # the run's metric is the same measure over the finer sub-step polyline
    assert c_hull - 0.05 <= res.metrics.min_clearance <= c_hull + 1e-9


@pytest.mark.parametrize("radius", [0.25, 0.45, 0.55, 1.0])
def test_hulls_through_the_bundled_moving_obstacles(radius):
    sc = load_scenario("moving-obstacles").with_changes(vehicle={"radius": radius})
    m = Simulation(sc).run().metrics
    assert m.reached and not m.collided, m


def test_half_metre_hull_through_the_bundled_moving_obstacles(hull_run):
    _, res = hull_run
    assert res.metrics.reached and not res.metrics.collided, res.metrics


def test_half_metre_hull_with_the_casadi_solver():
    m = Simulation(half_metre({"name": "mpc-fmcbf", "params": {"solver": "casadi"}})).run().metrics
    assert m.reached and not m.collided, m


def _until_collision(sc, switch_at: float | None = None, params: dict | None = None):
    sim = Simulation(sc)
    recs = []
    for rec in sim.steps():
        recs.append(rec)
        if switch_at is not None and rec.t >= switch_at and params:
            sim.set_params(params)
            params = None
        if rec.t > 70.0:
            break
    return sim, recs


def test_max_clearance_takes_the_rollout_keeping_most_clearance_when_the_cbf_cannot_hold():
    """At 50.4 s of the 0.5 m hull run no candidate of the 9 x 9, 5 x 5 and rescue grids
    keeps the CBF's decay: the step takes the one whose lowest predicted h is highest,
    not the highest CBF margin (the previous fallback, which goes on to collide), and the
    run goes on to the goal (hull_run)."""
    sim = Simulation(half_metre())
    while sim.t < 50.35:
        assert sim.step().decision.fallback in (None, "relax-no-reversing")
    sim.set_params({"record_candidates": True})
    d = sim.step().decision
    c = d.candidates
    assert d.fallback == "max-clearance" and d.iterations == 3 and len(c["u"]) == 731
    assert not any(c["cbf_ok"])
    h_min, margin = np.array(c["h_min"]), np.array(c["cbf_margin"])
    assert h_min[c["chosen"]] == h_min.max() > 0
    assert margin[c["chosen"]] < margin.max()  # not the least-violation choice


def test_the_least_violation_fallback_is_cornered_at_half_a_metre_not_blind_to_the_hull():
    """The cause of the collision at 0.5 m with the previous fallback (`fallback:
    least-violation`). The hull is in every field: at the
    contact the barrier term of mover 7 (grown by the hull) is at its zero level, with
    the exact distance from the hull, where the point vehicle's term still gives 0.3 m
    (0.51 m from the true disc, shortened by the field's stretch ahead of the mover).
    The planner saw it coming: its CBF had no feasible candidate for the last 3 s
    (least-violation), pressed between mover 7 and polygon 3, and the rescue search
    (`rescue_samples`, a 25 x 25 grid of the whole box at every such step) found no
    feasible candidate either: the run is the one without the rescue up to 50.4 s and
    collides at the same time. The escape existed at 48 s, while the grids still held
    feasible candidates: the same run switched to a 25 x 25 search there does not
    collide. Not a one-cell edge: 0.4999 m (less than the 0.5 m cell) is cornered the
    same way."""
    from planner.fields.barrier import moving_term

    sim, recs = _until_collision(half_metre(LEAST_VIOLATION))
    assert sim.status == "collided" and recs[-1].t == pytest.approx(53.8, abs=0.3)
    last, b = recs[-1], sim.planner.barrier
    x, y, t = np.array([last.x]), np.array([last.y]), last.t
    (true7,) = [m for m in sim.world.movers if m.index == 7]
    (term7,) = [m for m in b.movers if m.index == 7]
    exact = float(true7.signed_distance(x, y, np.array([t]))[0]) - 0.5
    assert 0 <= exact < 0.05
    assert float(term7.evaluate(x, y, t)[0]) * b.d_clip == pytest.approx(exact, abs=0.03)
    point = moving_term(true7, sim.world.grid.res, b.d_clip, sim.planner.params.k_v)
    assert float(point.evaluate(x, y, t)[0]) * b.d_clip > 0.25
    assert all(r.decision.fallback == "least-violation" for r in recs if r.t >= t - 3.0)
    fired = [r for r in recs if r.decision.iterations == 3]
    assert fired and all(r.decision.fallback == "least-violation" for r in fired)
    assert fired[0].t == pytest.approx(50.4, abs=0.05)
    assert [r.decision.fallback for r in recs if r.t < fired[0].t - 1e-9] == \
        [None] * (len(recs) - len(fired))

    without, plain = _until_collision(half_metre({"name": "mpc-fmcbf", "params": {
        "rescue_samples": 0, "fallback": "least-violation"}}))
    assert without.status == "collided" and plain[-1].t == pytest.approx(last.t)
    assert [(r.decision.u, r.decision.r) for r in plain[:len(recs) - len(fired)]] == \
        [(r.decision.u, r.decision.r) for r in recs[:len(recs) - len(fired)]]

    escaped, _ = _until_collision(half_metre(LEAST_VIOLATION), 48.0, {"samples": 25})
    assert escaped.status != "collided" and escaped.min_clearance > 0.3

    below_a_cell, _ = _until_collision(load_scenario("moving-obstacles").with_changes(
        vehicle={"radius": 0.4999}, planner=LEAST_VIOLATION))
    assert below_a_cell.status == "collided"
