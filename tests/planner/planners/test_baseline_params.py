"""The baselines' open parameters: each changes h as documented, bad values are refused
by name, and the defaults are the documented ones."""

from __future__ import annotations

import numpy as np
import pytest

from planner.planners.apfcbf import apf_barrier
from planner.planners.base import ParamError
from planner.planners.dc import (
    circle_distance,
    ellipse_distance,
    ellipse_equation_distance,
    ellipses_distance,
    obstacle_circles,
    obstacle_ellipses,
)
from planner.sim.simulation import Simulation, World
from planner.world.grid import Grid
from tests.helpers.worlds import WALLS, small

WALL = [{"kind": "polygon", "points": [[5, 19], [35, 19], [35, 21], [5, 21]]}]


def _barrier(sc, planner, params):
    sim = Simulation(sc, planner, params)
    sim.step()
    return sim.world, sim.planner


def _apf(params, sc=None):
    sc = sc or small(WALLS, res=0.5)
    w, pl = _barrier(sc, "mpc-apfcbf", params)
    X, Y = w.grid.mesh()
    return w.geometry.signed_distance(X, Y), pl.barrier.h


def test_apf_rho0_defaults_to_one_cell_and_sets_the_range_of_influence():
    d, h = _apf({})
    assert np.all(h[d > 0.5 + 0.1] == 1.0) and np.all(h[(d > 0.05) & (d < 0.4)] < 1.0)
    d, h = _apf({"rho0": 2.0})
    assert np.all(h[d > 2.0 + 0.1] == 1.0) and np.all(h[(d > 0.2) & (d < 1.8)] < 1.0)


def test_apf_profiles_and_gain_follow_their_formulas():
    rho0 = 2.0
    rho = np.array([0.25, 0.5, 1.0, 1.5, 1.9, 2.5])
    assert apf_barrier(rho, rho0, "linear") == pytest.approx(np.minimum(rho / rho0, 1.0))
    khatib = 1.0 / (1.0 + np.maximum(rho0 / rho - 1.0, 0.0) ** 2)
    assert apf_barrier(rho, rho0, "khatib") == pytest.approx(khatib)
    assert apf_barrier(np.array([1.0]), rho0, "khatib", gain=4.0)[0] == pytest.approx(0.2)
    assert apf_barrier(np.array([1.0]), rho0, "linear", gain=3.0)[0] == pytest.approx(0.25)
    assert apf_barrier(np.array([-0.5, 0.0]), rho0) == pytest.approx([-0.25, 0.0])


def test_apf_profile_and_gain_reach_the_planners_field():
    d, base = _apf({"rho0": 2.0})
    _, lin = _apf({"rho0": 2.0, "apf_profile": "linear"})
    _, strong = _apf({"rho0": 2.0, "apf_gain": 5.0})
    near, far = (d > 0.2) & (d < 0.9), (d > 1.1) & (d < 1.8)
    # the two potentials cross at rho0 / 2: linear is above Khatib's nearer, below beyond
    assert np.all(lin[near] > base[near]) and np.all(lin[far] < base[far])
    near = (d > 0.3) & (d < 1.7)
    assert np.all(strong[near] < base[near])  # a larger gain lowers h inside the range
    assert lin[near] == pytest.approx(d[near] / 2.0, abs=0.05)  # within the march's error


def test_dc_tile_bounds_each_piece_and_shape_ellipse_hugs_a_wall():
    sc = small(WALL)
    w = World.build(sc)
    occ, g = w.raster.occ, w.grid
    iy, ix = np.nonzero(occ)
    x, y = g.x0 + ix * g.res, g.y0 + iy * g.res
    for tile in (0.0, 2.0, 4.0):
        c = obstacle_circles(occ, g, tile)
        if tile > 0:  # a piece spans at most one tile: radius <= half its diagonal + a cell
            assert c[:, 2].max() <= tile / np.sqrt(2) + g.res + 1e-9
        e = obstacle_ellipses(occ, g, tile)
        inside = np.zeros(len(x), bool)
        for cx, cy, a, b, th in e:
            px, py = x - cx, y - cy
            q = np.hypot((np.cos(th) * px + np.sin(th) * py) / a,
                         (-np.sin(th) * px + np.cos(th) * py) / b)
            inside |= q <= 1 + 1e-9
        assert inside.all()
    assert len(obstacle_circles(occ, g, 2.0)) > len(obstacle_circles(occ, g, 4.0)) > 1
    # one whole 30 m x 2 m wall: a circle reaches 15 m either side, the ellipse ~2 m
    _, circ = _barrier(sc, "mpc-dc", {"tile": 0.0, "d_clip": 5.0})
    _, ell = _barrier(sc, "mpc-dc", {"tile": 0.0, "dc_shape": "ellipse", "d_clip": 5.0})
    beside = (20.0, 26.0)  # 5 m above the wall's middle
    assert circ.barrier.static_at(*beside) < 0  # inside the enclosing circle
    assert 0.3 < ell.barrier.static_at(*beside) <= 1.0
    assert ell.barrier.static_at(20.0, 20.0) < 0


def test_dc_circle_field_in_a_band_equals_the_every_circle_minimum():
    """The banded field (numpy and compiled) is the brute-force minimum bit for bit
    wherever it is below the band, and at least the band elsewhere: so MPC-DC's
    h = clip(d / d_clip) is unchanged by only visiting nodes near each circle."""
    rng = np.random.default_rng(3)
    g = Grid((81, 121), 0.25, -3.0, 2.0)
    circles = np.column_stack([rng.uniform(-5, 30, 300), rng.uniform(0, 25, 300),
                               rng.uniform(0.2, 2.0, 300)])
    full = circle_distance(circles, g)
    for band in (0.5, 3.0, 40.0):
        near = full < band
        for compiled in (False, True):
            d = circle_distance(circles, g, band, compiled=compiled)
            assert np.array_equal(d[near], full[near])
            assert (d[~near] >= band).all()
            assert np.array_equal(np.clip(d / band, -1, 1), np.clip(full / band, -1, 1))


def test_ellipse_distance_is_exact_outside():
    a, b = 5.0, 1.0
    t = np.linspace(0, 2 * np.pi, 100001)
    pts = np.array([[6.0, 0.0], [0.0, 3.0], [4.0, 2.0], [-7.0, -1.5]])
    ref = [np.hypot(a * np.cos(t) - px, b * np.sin(t) - py).min() for px, py in pts]
    assert ellipse_distance(pts[:, 0], pts[:, 1], a, b) == pytest.approx(ref, abs=1e-4)
    assert ellipse_distance(np.array([0.0]), np.array([0.5]), a, b)[0] < 0


def test_dc_as_ref_24_fits_one_ellipse_per_component_and_takes_the_equation_distance():
    two = WALL + [{"kind": "circle", "center": [20, 8], "radius": 2.0}]
    sc = small(two)
    _, tiles = _barrier(sc, "mpc-dc", {"d_clip": 5.0})
    _, e24 = _barrier(sc, "mpc-dc", {"dc_model": "ellipses", "d_clip": 5.0})
    assert len(e24.circles) == 2  # the wall and the disc: one ellipse each, no tiles
    assert len(tiles.circles) > 2  # the default model: 2 m pieces
    cx, cy, a, b, th = max(e24.circles, key=lambda e: e[2])  # the wall's ellipse
    assert abs(np.sin(th)) < 1e-9 and a > 5 * b  # along the wall
    # h from the equation: b (q - 1) / d_clip, here 3 m above the wall's middle
    q = np.hypot(0.0 / a, (23.0 - cy) / b)
    assert e24.barrier.static_at(cx, 23.0) == pytest.approx(min(1.0, b * (q - 1) / 5.0),
                                                            abs=0.02)
    # the equation's distance is the true one on the minor axis, below it elsewhere
    px, py = np.array([0.0, 8.0, 6.0]), np.array([3.0, 0.0, 2.0])
    eq, ex = ellipse_equation_distance(px, py, 5.0, 1.0), ellipse_distance(px, py, 5.0, 1.0)
    assert eq[0] == pytest.approx(ex[0]) and (eq[1:] < ex[1:]).all()
    # both models run to the goal where the ellipses leave room (two discs); where a
    # wall's ellipse overhangs the only passage the ellipse model stalls, the tiles reach
    discs = [{"kind": "circle", "center": [14, 14], "radius": 3.0},
             {"kind": "circle", "center": [26, 24], "radius": 3.0}]
    for params in ({}, {"dc_model": "ellipses"}):
        res = Simulation(small(discs), "mpc-dc", params).run()
        assert res.metrics.reached and not res.metrics.collided
    walled = small([{"kind": "polygon", "points": [[0, 19], [34, 19], [34, 21], [0, 21]]}])
    assert Simulation(walled, "mpc-dc", {}).run().metrics.reached
    assert not Simulation(walled, "mpc-dc", {"dc_model": "ellipses"}).run().metrics.reached


def test_compiled_ellipse_fields_equal_numpy():
    rng = np.random.default_rng(5)
    g = Grid((61, 81), 0.25, 0.0, 0.0)
    e = np.column_stack([rng.uniform(0, 20, 40), rng.uniform(0, 15, 40),
                         rng.uniform(1.0, 3.0, 40), rng.uniform(0.3, 1.0, 40),
                         rng.uniform(-3, 3, 40)])
    for equation in (False, True):
        ref = ellipses_distance(e, g, 2.0, equation)
        got = ellipses_distance(e, g, 2.0, equation, compiled=True)
        near = ref < 2.0
        assert np.allclose(got[near], ref[near], rtol=0, atol=1e-12)
        assert (got[~near] >= 2.0 - 1e-12).all()


@pytest.mark.parametrize(("planner", "params", "name"), [
    ("mpc-apfcbf", {"rho0": 0}, "rho0"),
    ("mpc-apfcbf", {"apf_gain": -1}, "apf_gain"),
    ("mpc-apfcbf", {"apf_profile": "cubic"}, "apf_profile"),
    ("mpc-dc", {"tile": -2}, "tile"),
    ("mpc-dc", {"dc_shape": "square"}, "dc_shape"),
    ("mpc-dc", {"dc_model": "blobs"}, "dc_model"),
    ("mpc-fmcbf", {"tc_inside": "open"}, "tc_inside"),
    ("mpc-fmcbf", {"apf_gain": 2}, "apf_gain"),
])
def test_bad_baseline_parameters_are_refused_by_name(planner, params, name):
    with pytest.raises(ParamError, match=name):
        Simulation(small([]), planner, params)
