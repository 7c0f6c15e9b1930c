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


def test_qlearning_reaches_the_coastal_goal_with_its_defaults():
    from planner.contract.scenario import load_scenario

    sim = Simulation(load_scenario("coastal"), "qlearning")
    res = sim.run()
    st = sim.planner.stats()
    assert res.metrics.reached and not res.metrics.collided
    assert st["episodes"] < sim.planner.params.episodes  # stopped on a stable greedy path
    # the straight line start-goal is a lower bound of a collision-free path's length
    sc = sim.scenario
    assert res.metrics.path_length >= math.hypot(sc.goal.x - sc.start.x,
                                                 sc.goal.y - sc.start.y) - 1.0


def test_the_q_grid_does_not_grow_the_obstacles():
    from planner.planners._qlearning_kernel import transitions
    from planner.planners.geometric import MOVES

    free = np.ones((9, 9), bool)
    free[4, 5] = False  # one blocked field node, right of the centre
    node_free, nxt, rew = transitions(free, 2, 1.0, (4, 4), 0.99, 5.0, MOVES)
    assert node_free.all()  # every coarse node (even field indices) is free: not grown
    nxt = nxt.reshape(5, 5, 8)
    centre = 2 * 5 + 2  # coarse (2, 2) = field (4, 4)
    a_east = MOVES.index((0, 1, 1.0))
    a_north = MOVES.index((1, 0, 1.0))
    assert nxt[2, 2, a_east] == centre  # (4, 4) -> (4, 6) crosses the blocked (4, 5)
    assert nxt[2, 2, a_north] == 3 * 5 + 2  # (4, 4) -> (6, 4) is free
    a_ne = MOVES.index((1, 1, math.sqrt(2.0)))
    assert nxt[2, 2, a_ne] == centre  # its first field step would cut the blocked corner


def test_the_compiled_training_loop_equals_its_python_form():
    from planner.planners import _qlearning_kernel as K
    from planner.planners.geometric import MOVES

    free = np.ones((21, 21), bool)
    free[8:14, 4:18] = False
    _, nxt, rew = K.transitions(free, 2, 1.0, (10, 10), 0.99, 5.0, MOVES)
    out = []
    for train in (K.train, K.train.py_func):
        Q = np.zeros(nxt.size)
        res = train(Q, nxt, rew, 0, 10 * 11 + 10, 200, 500, 0.5, 0.99, 1.0, 0.05, 20, 4, 3)
        out.append((res, Q))
    assert out[0][0] == out[1][0] and np.array_equal(out[0][1], out[1][1])
    assert out[0][0][2] > 0  # the greedy path reaches the goal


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
