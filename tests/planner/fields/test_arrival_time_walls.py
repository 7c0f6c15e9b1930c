"""T_C never leaks through a wall, whatever its thickness in cells and the grid's
resolution, and look-ups from the water near walls still see a sensible gradient."""

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.fields.arrival_time import arrival_time
from planner.sim.simulation import run
from planner.world.interp import bilinear
from tests.planner.fields.test_fields import _world

SIZE = 40.0


def _wall(res: float, cells: int):
    """A wall from x = 0 to about 30 m, `cells` node rows thick, its faces midway between
    node rows and columns; returns the grid, the raster and the free nodes' corners
    (x, y_below, y_above) that a path around the wall's end passes on this grid."""
    y0 = 20.0 - 0.5 * res
    y1 = y0 + cells * res
    x1 = 30.0 - 0.5 * res
    wall = {"kind": "polygon", "points": [[0, y0], [x1, y0], [x1, y1], [0, y1]]}
    sc, grid, raster, _ = _world([wall], res=res, size=SIZE)
    iy = np.flatnonzero(raster.occ[:, grid.index(10.0, 20.0)[1]])
    assert len(iy) == cells
    return grid, raster, (x1 + 0.5 * res, y0 - 0.5 * res, y1 + 0.5 * res)


def _around(p, goal, corner):
    """Shortest water path from p (below the wall) to the goal (above) around its end."""
    cx, cb, ca = corner
    return np.hypot(cx - p[0], cb - p[1]) + (ca - cb) + np.hypot(cx - goal[0], goal[1] - ca)


@pytest.mark.parametrize("res", [1.0, 0.5, 0.25])
@pytest.mark.parametrize("cells", [1, 2, 3, 4])
def test_t_c_beyond_a_thin_wall_is_the_around_the_wall_distance(res, cells):
    grid, raster, corner = _wall(res, cells)
    goal = (5.0, 32.0)  # above the wall; the far side is below it
    at = arrival_time(raster.occ, grid, goal)
    face = corner[1] + 0.5 * res  # the wall's far face
    for x in (3.0, 8.0, 15.0):
        for gap in (0.1 * res, 0.5 * res, 1.5 * res):  # just off the far face and beyond
            p = (x, face - gap)
            t = float(bilinear(at.T, grid, *p))
            assert t == pytest.approx(_around(p, goal, corner), rel=0.02), (x, gap)
    # On the goal's side a look-up next to the wall is the straight distance; a one-cell
    # wall's nodes border both sides and take the higher side's value (a ridge in the
    # goal side's last half cell, never a descent on the far side).
    px, py = 15.0, corner[2] - 0.4 * res
    straight = np.hypot(px - goal[0], py - goal[1])
    t = float(bilinear(at.T, grid, px, py))
    if cells > 1:
        assert t == pytest.approx(straight, rel=0.02)
    else:
        assert t >= straight - 0.02 * straight


def test_look_ups_next_to_a_wall_keep_the_waters_gradient():
    """Half a cell from a long wall the look-up still falls toward the goal along the
    wall and does not fall into the wall."""
    grid, raster, corner = _wall(0.5, 4)
    at = arrival_time(raster.occ, grid, (38.0, 10.0))  # below the wall, to the right
    xs = np.linspace(2.0, 26.0, 25)
    y = corner[1] + 0.15  # between the last water row and the wall's first row
    t = bilinear(at.T, grid, xs, np.full_like(xs, y))
    assert (np.diff(t) < 0).all()  # along the wall: downhill toward the goal
    below = bilinear(at.T, grid, xs, np.full_like(xs, y - 0.5))
    assert (t >= below - 1e-9).all() and (t - below < 3.0).all()  # rises gently into it
    assert np.isfinite(at.T).all()


@pytest.mark.parametrize("res", [1.0, 0.5, 0.25])
def test_narrow_waterway_is_reached_at_every_resolution(res):
    sc = load_scenario("narrow-waterway")
    sc = sc.with_changes(map={**sc.map.model_dump(), "resolution": res})
    m = run(sc).metrics
    assert m.reached and not m.collided and m.min_clearance > 0.1
