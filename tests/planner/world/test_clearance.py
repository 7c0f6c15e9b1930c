"""The bucketed exact clearance (planner/world/clearance.py) against shapely: the same distance
(to 1e-12 m) and the same collisions on every step of whole runs, on polylines that
cross, touch, enter or stay inside obstacles, and a run's records unchanged."""

import numpy as np
import pytest

from planner.contract.scenario import bundled_names, load_scenario, parse_scenario
from planner.sim.simulation import Simulation
from planner.world.clearance import StaticClearance, static_clearance
from tests.helpers.worlds import open_map

pytest.importorskip("numba")

TOL = 1e-12  # m: GEOS's arithmetic, so equal in practice; a ulp of slack


def _reference(geometry, xy):
    return geometry.polyline_distance(xy), bool(geometry.inside(xy[:, 0], xy[:, 1]).any())


def _step_polylines(sim, times=None):
    """Every polyline the run checked, captured on the way (and its times into `times`)."""
    seen = []
    inner = sim.world.clearance

    def spy(xy, t):
        seen.append(np.array(xy))
        if times is not None:
            times.append(np.array(t))
        return inner(xy, t)

    sim.world.clearance = spy
    while not sim.done and len(seen) < 1500:
        sim.step()
    return seen


SMALL = [n for n in bundled_names(depth=False) if n != "archipelago-500m"]  # 2D worlds


@pytest.mark.parametrize("name", SMALL)
def test_equal_to_shapely_on_every_step_of_a_bundled_run(name):
    sim = Simulation(load_scenario(name))
    if sim.world.geometry.empty:  # only movers: nothing static to bucket
        assert static_clearance(sim.world.geometry) is None
        return
    fast = StaticClearance(sim.world.geometry)
    polylines = _step_polylines(sim)
    assert len(polylines) > 100
    for xy in polylines:
        d, hit = fast.polyline(xy)
        ref_d, ref_hit = _reference(sim.world.geometry, xy)
        assert abs(d - ref_d) <= TOL, (xy, d, ref_d)
        assert hit == ref_hit


def _box_world():
    return parse_scenario(open_map(map={"width": 60.0, "height": 60.0, "resolution": 0.5},
                                   obstacles=[
        {"kind": "polygon", "points": [[20, 20], [30, 20], [30, 30], [20, 30]]},
        {"kind": "circle", "center": [45, 45], "radius": 3.0}],
                                   goal={"x": 55.0, "y": 55.0, "tolerance": 1.0}))


def test_crossing_touching_and_inside_polylines_agree_with_shapely():
    geometry = Simulation(_box_world()).world.geometry
    fast = StaticClearance(geometry)
    rng = np.random.default_rng(3)
    cases = [
        np.array([[19.0, 25.0], [21.0, 25.0]]),  # crosses the square's edge
        np.array([[19.0, 25.0], [20.0, 25.0]]),  # ends on it: touching, not inside
        np.array([[25.0, 25.0], [25.1, 25.0]]),  # deep inside
        np.array([[10.0, 10.0]]),  # one point
        np.array([[10.0, 10.0], [10.0, 10.0], [10.2, 10.0]]),  # a repeated point
        np.array([[1.9, 1.9], [2.1, 2.1], [4.3, 1.7]]),  # spans buckets
    ]
    for _ in range(3000):  # short random steps all over the map, many near the edges
        p = rng.uniform(15.0, 50.0, 2)
        step = rng.normal(0.0, 0.2, (10, 2)).cumsum(axis=0)
        cases.append(np.vstack([p, p + step]))
    hits = 0
    for xy in cases:
        d, hit = fast.polyline(xy)
        ref_d, ref_hit = _reference(geometry, xy)
        assert abs(d - ref_d) <= TOL, (xy, d, ref_d)
        assert hit == ref_hit, xy
        hits += hit
    assert fast.polyline(cases[0]) == (0.0, True)
    assert fast.polyline(cases[1]) == (0.0, False)
    assert fast.polyline(cases[2])[1] is True
    assert 50 < hits < len(cases) - 50  # both outcomes were exercised


@pytest.mark.parametrize("name", ["moving-obstacles", "narrow-waterway"])
def test_run_records_are_unchanged_by_the_bucketed_clearance(name):
    a = Simulation(load_scenario(name))
    b = Simulation(load_scenario(name))
    b.world._static = None  # shapely on every step, as before
    ra, rb = a.run(), b.run()
    assert a.status == b.status and len(ra.records) == len(rb.records)
    assert a.trajectory.to_dict() == b.trajectory.to_dict()
    ca = np.array([r.clearance for r in ra.records])
    cb = np.array([r.clearance for r in rb.records])
    np.testing.assert_allclose(ca, cb, rtol=0, atol=TOL)
    assert ra.metrics.min_clearance == rb.metrics.min_clearance


def test_a_chain_of_polylines_through_obstacles_agrees_with_shapely():
    """Each polyline starts where the last ended (as a run's steps do), so the side is
    carried from one to the next: in, out and through the square and the circle."""
    geometry = Simulation(_box_world()).world.geometry
    fast = StaticClearance(geometry)
    rng = np.random.default_rng(5)
    p = np.array([15.0, 25.0])
    inside = 0
    for k in range(2500):  # a random walk drifting back and forth across both shapes
        aim = np.array([35.0, 25.0]) if (k // 250) % 2 == 0 else np.array([45.0, 45.0])
        step = rng.normal(0.0, 0.15, (10, 2)) + 0.02 * (aim - p) / 10
        xy = np.vstack([p, p + step.cumsum(axis=0)])
        d, hit = fast.polyline(xy)
        ref_d, ref_hit = _reference(geometry, xy)
        assert abs(d - ref_d) <= TOL and hit == ref_hit, (k, xy)
        inside += bool(geometry.inside(xy[-1:, 0], xy[-1:, 1])[0])
        p = xy[-1]
    assert 100 < inside < 2400  # the walk was inside and outside


@pytest.mark.parametrize("hull", [0.0, 0.4])
def test_moving_circles_distance_equals_signed_distance_on_every_step(hull):
    sc = load_scenario("moving-obstacles").model_dump()
    sc["vehicle"] = {"radius": hull}
    sim = Simulation(parse_scenario(sc))
    times = []
    polylines = _step_polylines(sim, times)
    moving = sim.world._moving
    assert len(moving._circles) == len(sim.world.movers) > 0 and len(polylines) > 300
    for xy, t in zip(polylines, times, strict=True):
        ref = min(float(m.signed_distance(xy[:, 0], xy[:, 1], t).min())
                  for m in sim.world.movers)
        assert moving.distance(xy, t) == ref


@pytest.mark.parametrize("name", ["narrow-waterway", "moving-obstacles"])
def test_pruned_kernel_equals_every_pair_to_the_bit(name):
    """The kernel skips segments whose bounding box is farther than the best so far:
    the minimum over every pair (GEOS's segment arithmetic) is the same to the bit, on a
    run's polylines against all the boundary's segments, moved about and cut to one
    point."""
    from planner.world import _clearance_kernel as K

    sim = Simulation(load_scenario(name))
    segs = StaticClearance(sim.world.geometry)._segs
    every = np.arange(len(segs))
    rng = np.random.default_rng(7)
    polylines = _step_polylines(sim)[::7]
    for xy in polylines + [xy + rng.normal(0.0, 3.0, xy.shape) for xy in polylines]:
        xy = np.ascontiguousarray(xy)
        ref = min(K._segment_segment(*xy[i], *xy[i + 1], *s)
                  for s in segs for i in range(len(xy) - 1))
        assert K.polyline_distance(xy, segs, every) == ref
        assert K.polyline_distance(xy[:1], segs, every) == min(
            K._point_segment(*xy[0], *s) for s in segs)
