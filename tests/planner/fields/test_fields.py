"""The fast-marching fields: values users and the planner rely on."""

import numpy as np
import pytest
import skfmm

from planner.contract.scenario import parse_scenario
from planner.fields.arrival_time import arrival_time
from planner.fields.barrier import (
    distance_field,
    fmm_static_barrier,
    max_distance,
    moving_term,
)
from planner.world.geometry import moving_obstacles, static_union
from planner.world.grid import Grid, rasterise, seed_phi
from planner.world.interp import Lookup, bilinear
from tests.helpers.worlds import open_map


def _world(obstacles, res=0.5, size=40.0):
    sc = parse_scenario(open_map(obstacles=obstacles,
                                 map={"width": size, "height": size, "resolution": res}))
    grid = Grid.for_map(size, size, res)
    geom = static_union(sc)
    raster = rasterise(geom, grid)
    return sc, grid, raster, seed_phi(raster.occ, raster.sd, res)


CIRCLE = {"kind": "circle", "center": [20.0, 20.0], "radius": 4.0}
SQUARE = {"kind": "polygon", "points": [[8, 26], [14, 26], [14, 32], [8, 32]]}


@pytest.mark.parametrize("d_clip", [None, 3.0])
def test_barrier_is_zero_on_obstacle_boundaries(d_clip):
    _, grid, _, phi = _world([CIRCLE, SQUARE])
    bf = fmm_static_barrier(phi, grid, 0.2, d_clip)
    ang = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    on_circle = bf.static_at(20 + 4 * np.cos(ang), 20 + 4 * np.sin(ang))
    s = np.linspace(8.5, 13.5, 20)
    on_square = np.concatenate([bf.static_at(s, np.full_like(s, 26.0)),
                                bf.static_at(np.full_like(s, 14.0), s + 18)])
    # the zero level lies within a tenth of a cell (5 cm here) of the true boundary;
    # thresholding the grid instead would put it up to half a cell off
    tol = 0.1 * grid.res / bf.d_clip
    assert np.abs(on_circle).max() < tol
    assert np.abs(on_square).max() < tol


def test_barrier_is_negative_inside_and_one_beyond_d_clip():
    _, grid, _, phi = _world([CIRCLE])
    bf = fmm_static_barrier(phi, grid, d_clip=3.0)
    inside = bf.static_at(np.array([20.0, 21.0, 17.0]), np.array([20.0, 22.0, 19.0]))
    assert (inside < 0).all()
    far = bf.static_at(np.array([20.0, 20.0, 32.0]), np.array([27.5, 35.0, 20.0]))
    np.testing.assert_array_equal(far, 1.0)
    just_in_band = bf.static_at(np.array([20.0]), np.array([24.0 + 2.9]))
    assert 0.9 < just_in_band[0] < 1.0


def test_paper_clip_is_alpha_times_max_distance():
    _, grid, _, phi = _world([CIRCLE])
    bf = fmm_static_barrier(phi, grid, alpha_clip=0.2)
    full = distance_field(phi, grid.res)
    assert bf.d_clip == pytest.approx(0.2 * full.max(), rel=0.01)
    # normalise, clip at alpha_clip, normalise (paper Fig. 4) equals min(d / d_clip, 1)
    paper = np.minimum(full / full.max(), 0.2) / 0.2
    band = full > 0
    np.testing.assert_allclose(bf.h[band], paper[band], atol=0.02)


def test_max_distance_matches_the_full_march():
    _, grid, _, phi = _world([CIRCLE, SQUARE])
    assert max_distance(phi, grid.res) == pytest.approx(
        distance_field(phi, grid.res).max(), rel=0.01)


def test_narrow_band_gives_the_full_march_values_inside_the_band():
    _, grid, _, phi = _world([CIRCLE, SQUARE])
    full = distance_field(phi, grid.res)
    narrow = distance_field(phi, grid.res, narrow=3.0)
    band = np.abs(full) < 2.5
    np.testing.assert_allclose(narrow[band], full[band], atol=1e-9)


def test_arrival_time_is_euclidean_on_an_open_map():
    grid = Grid.for_map(100.0, 100.0, 0.5)
    goal = (97.0, 50.0)
    at = arrival_time(np.zeros(grid.shape, bool), grid, goal)
    X, Y = grid.mesh()
    d = np.hypot(X - goal[0], Y - goal[1])
    far = d > 5.0
    assert np.abs(at.T[far] / d[far] - 1).max() < 0.02
    assert at.T[grid.index(*goal)] == pytest.approx(0.0, abs=0.05)


def test_arrival_time_is_finite_and_goes_around_walls():
    wall = {"kind": "polygon", "points": [[18, 0], [22, 0], [22, 34], [18, 34]]}
    sc, grid, raster, _ = _world([wall])
    at = arrival_time(raster.occ, grid, (35.0, 5.0))
    assert np.isfinite(at.T).all()
    # from (5, 5) the shortest route rounds the wall's top corners (18, 34), (22, 34)
    direct = np.hypot(30, 0)
    around = np.hypot(13, 29) + 4 + np.hypot(13, 29)
    assert bilinear(at.T, grid, 5.0, 5.0) == pytest.approx(around, rel=0.03)
    assert bilinear(at.T, grid, 5.0, 5.0) > direct
    # an enclosed pocket is finite and above every reachable value
    ring = np.zeros(grid.shape, bool)
    iy0, ix0 = grid.index(28, 20)
    iy1, ix1 = grid.index(36, 28)
    ring[iy0:iy1 + 1, ix0:ix1 + 1] = True
    ring[iy0 + 2:iy1 - 1, ix0 + 2:ix1 - 1] = False
    at2 = arrival_time(ring, grid, (5.0, 5.0))
    inside = at2.T[iy0 + 4, ix0 + 4]
    reachable = at2.T[~ring][at2.T[~ring] < at2.unreachable_value]
    assert np.isfinite(at2.T).all() and inside > reachable.max()


def test_moving_obstacle_band_reaches_further_ahead_than_behind():
    sc = parse_scenario(open_map(obstacles=[
        {"kind": "circle", "center": [20, 20], "radius": 3.0, "velocity": [0.5, -0.525]}]))
    (mover,) = moving_obstacles(sc)
    term = moving_term(mover, 0.5, d_clip=4.0, k_v=1.43)
    v = np.array([0.5, -0.525]) / np.hypot(0.5, -0.525)
    s = np.linspace(0, 20, 801)

    def reach(direction):
        pts = np.array([20.0, 20.0])[None, :] + (3.0 + s)[:, None] * direction[None, :]
        h = term.evaluate(pts[:, 0], pts[:, 1], 0.0)
        return s[np.argmax(h >= 1.0 - 1e-9)]

    ahead, behind = reach(v), reach(-v)
    assert behind == pytest.approx(4.0, abs=0.3)
    assert ahead >= 1.5 * behind
    # the term moves with the obstacle: at t = 10 s the boundary is 10 v further on
    c10 = np.array([20.0, 20.0]) + 10 * np.array([0.5, -0.525])
    assert abs(term.evaluate(c10[0] + 3.0, c10[1], 10.0)) < 0.05


def test_bilinear_is_exact_on_linear_fields_and_clamps():
    grid = Grid((11, 21), 0.5, 1.0, 2.0)
    X, Y = grid.mesh()
    F = 3 * X - 2 * Y + 1
    x = np.array([1.0, 3.3, 10.9, 5.55])
    y = np.array([2.0, 4.1, 6.9, 3.3])
    np.testing.assert_allclose(bilinear(F, grid, x, y), 3 * x - 2 * y + 1)
    np.testing.assert_allclose(Lookup(grid, x, y)(F), 3 * x - 2 * y + 1)
    assert bilinear(F, grid, -50.0, 2.0) == pytest.approx(3 * 1.0 - 4 + 1)


def test_seeding_puts_the_zero_contour_on_the_true_boundary():
    _, grid, raster, phi = _world([CIRCLE])
    d = skfmm.distance(phi, dx=grid.res)
    X, Y = grid.mesh()
    exact = np.hypot(X - 20, Y - 20) - 4
    near = np.abs(exact) < 1.0
    err = np.abs(d[near] - exact[near])
    assert err.max() < 0.1 and err.mean() < 0.03
    # a sign-only seed (what thresholding the grid gives) is several times worse
    crude = skfmm.distance(np.where(raster.occ, -1.0, 1.0), dx=grid.res)
    assert np.abs(crude[near] - exact[near]).mean() > 3 * err.mean()
