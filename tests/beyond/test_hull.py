"""The vehicle hull (`vehicle.radius`): configuration-space fields, clearance and
collision measured from the hull."""

import dataclasses

import numpy as np
import pytest

from planner.scenario import ScenarioError, load_scenario, parse_scenario
from planner.sim import Simulation, World
from tests.core.conftest import open_map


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


@pytest.fixture(scope="module")
def hull_run():
    sc = load_scenario("moving-obstacles").with_changes(vehicle={"radius": 0.5})
    sim = Simulation(sc)
    return sim, sim.run()


def test_hull_clearance_of_a_run_is_its_centre_clearance_minus_half_a_metre(hull_run):
    sim, res = hull_run
    point = dataclasses.replace(sim.world, hull=0.0)  # the same trajectory, from its centre
    tr = res.trajectory
    xy, t = np.column_stack([tr.x, tr.y]), np.asarray(tr.t)
    c_hull, hit = sim.world.clearance(xy, t)
    c_centre, _ = point.clearance(xy, t)
    if not hit:
        assert c_hull == pytest.approx(c_centre - 0.5, abs=1e-9)
        # the run's metric is the same measure over the finer sub-step polyline
        assert c_hull - 0.05 <= res.metrics.min_clearance <= c_hull + 1e-9
    else:
        assert c_centre < 0.5 and res.metrics.min_clearance == 0.0


@pytest.mark.parametrize("radius", [0.25, 0.45, 0.55, 1.0])
def test_hulls_through_the_bundled_moving_obstacles(radius):
    sc = load_scenario("moving-obstacles").with_changes(vehicle={"radius": radius})
    m = Simulation(sc).run().metrics
    assert m.reached and not m.collided, m


@pytest.mark.xfail(strict=True, reason="measured: at exactly 0.5 m the vehicle passes ahead "
                   "of mover 7 and is cornered against polygon 3 at t = 53.8 s (0.45 and "
                   "0.55 m reach); see docs/beyond.md")
def test_half_metre_hull_through_the_bundled_moving_obstacles(hull_run):
    _, res = hull_run
    assert res.metrics.reached and not res.metrics.collided, res.metrics
