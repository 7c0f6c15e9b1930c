"""A*, FMM and Q-learning: path quality, optimality, determinism, replanning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planner.planners.astar import astar
from planner.planners.geometric import MOVES, path_length
from planner.sim.simulation import Simulation, World
from planner.worlds.generate import maze
from tests.helpers.worlds import small


@pytest.mark.parametrize("planner", ["astar", "fmm"])
def test_path_on_open_map_is_within_1_percent_of_straight_line(open_world, planner):
    sim = Simulation(open_world, planner)
    res = sim.run()
    assert res.metrics.reached and not res.metrics.collided
    sc = open_world
    straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y)
    assert path_length(sim.planner.path) <= 1.01 * straight
    # the run stops at the goal circle: metrics are the path's own, followed at u_max
    assert res.metrics.path_length <= 1.01 * (straight - sc.goal.tolerance)
    assert res.metrics.travel_time == pytest.approx(res.metrics.path_length / 2.0, abs=0.02)


def _dijkstra_octile(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> float:
    """Independent reference: Dijkstra on the same 8-connected, no-corner-cutting graph."""
    ny, nx = occ.shape
    rows, cols, w = [], [], []
    for iy in range(ny):
        for ix in range(nx):
            if occ[iy, ix]:
                continue
            for diy, dix, step in MOVES:
                jy, jx = iy + diy, ix + dix
                if not (0 <= jy < ny and 0 <= jx < nx) or occ[jy, jx]:
                    continue
                if diy and dix and (occ[iy, jx] or occ[jy, ix]):
                    continue
                rows.append(iy * nx + ix)
                cols.append(jy * nx + jx)
                w.append(step)
    g = coo_matrix((w, (rows, cols)), shape=(ny * nx, ny * nx)).tocsr()
    return float(dijkstra(g, indices=a[0] * nx + a[1])[b[0] * nx + b[1]])


def test_astar_on_a_maze_finds_the_optimal_octile_length():
    sc = maze(seed=3, size=30.0, resolution=1.0, rooms=5)
    occ = World.build(sc).raster.occ
    a = (int(round(sc.start.y)), int(round(sc.start.x)))
    b = (int(round(sc.goal.y)), int(round(sc.goal.x)))
    nodes, cells = astar(occ, a, b)
    assert cells == pytest.approx(_dijkstra_octile(occ, a, b), abs=1e-9)
    steps = np.diff(np.asarray(nodes), axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)  # 8-neighbour moves only
    assert not occ[tuple(np.asarray(nodes).T)].any()


def test_astar_serpentine_length_is_the_hand_computed_octile_length():
    # one wall with a gap at the far end: the optimal path is known in closed form
    occ = np.zeros((11, 11), bool)
    occ[5, 0:9] = True
    nodes, cells = astar(occ, (0, 0), (10, 0))
    # no corner cutting at the wall's end: (0,0) -> (4,9) octile, two straight steps
    # through the gap at (5,9), then (6,9) -> (10,0) octile again
    expected = 2 * (4 * math.sqrt(2) + 5) + 2
    assert cells == pytest.approx(expected)


def test_qlearning_with_a_fixed_seed_gives_the_same_path_twice():
    sc = small([{"kind": "circle", "center": [20, 18], "radius": 5.0}], size=30.0,
               goal=(26.0, 27.0))
    paths = []
    for _ in range(2):
        sim = Simulation(sc, "qlearning", {"episodes": 400})
        sim.step()
        paths.append(sim.planner.path.copy())
        assert sim.planner.stats()["episodes"] >= 1
    assert np.array_equal(paths[0], paths[1])
    res = Simulation(sc, "qlearning", {"episodes": 400}).run()
    assert res.metrics.reached and not res.metrics.collided


def test_qlearning_training_is_bounded_by_its_episode_cap():
    sc = small([], size=20.0, goal=(17.0, 17.0))
    sim = Simulation(sc, "qlearning", {"episodes": 30, "check_every": 1000})
    sim.step()
    st = sim.planner.stats()
    assert st["episodes"] == 30
    assert st["updates"] <= 30 * sim.planner.params.max_episode_steps


@pytest.mark.parametrize("planner", ["astar", "fmm", "qlearning"])
def test_geometric_planners_replan_as_the_sonar_reveals_walls(walled_world, planner):
    sim = Simulation(walled_world, planner)
    res = sim.run()
    assert res.metrics.reached and not res.metrics.collided
    assert sim.planner.plans >= 2  # the first plan ran straight into the unseen wall


def test_no_path_stops_the_vehicle_and_says_so():
    sc = small([{"kind": "polygon", "points": [[0, 15], [40, 15], [40, 17], [0, 17]]}],
               max_time=2.0)
    res = Simulation(sc, "astar").run()
    assert res.metrics.status == "timeout" and res.metrics.path_length == 0.0
    assert res.records[0].decision.fallback == "no-path"
