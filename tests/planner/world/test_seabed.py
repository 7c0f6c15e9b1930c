"""The seabed kinds and the 3D geometry's exact distances (issue 22)."""

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planner.world.geometry3d import Prism, build_geometry3d, rasterise3d
from planner.world.grid3d import Grid3D
from planner.world.seabed import build_seabed

MOUNT = NS(kind="seamount", base=-20.0, peak=-6.0, center=(50.0, 50.0), radius=25.0)
CANYON = NS(kind="canyon", floor=-18.0, rim=-5.0, points=[(10.0, 50.0), (90.0, 60.0)],
            width=16.0)


def test_each_kind_has_its_documented_heights():
    mount = build_seabed(MOUNT, 100, 100, -20, 0)
    assert mount.height(50, 50) == pytest.approx(-6.0)
    assert mount.height(50 + 12.5, 50) == pytest.approx(-13.0, abs=1e-3)  # half-way up
    assert mount.height(90, 90) == pytest.approx(-20.0)
    canyon = build_seabed(CANYON, 100, 100, -20, 0)
    assert canyon.height(50, 55) == pytest.approx(-18.0, abs=1e-3)  # on the axis
    assert canyon.height(50, 20) == pytest.approx(-5.0)
    shelf = build_seabed(NS(kind="shelf", z_shore=-2.0, z_far=-18.0, direction=0.0),
                         100, 100, -20, 0)
    assert shelf.height(0, 30) == pytest.approx(-2.0)
    assert shelf.height(100, 70) == pytest.approx(-18.0)
    assert shelf.height(25, 5) == pytest.approx(-6.0)
    grid = build_seabed(NS(kind="grid", origin=(0.0, 0.0), cell=50.0,
                           z=[[-4.0, -8.0, -9.0], [-10.0, -12.0, -14.0],
                              [-16.0, -18.0, -30.0]]), 100, 100, -20, 0)
    assert grid.height(0, 100) == pytest.approx(-4.0)  # rows[0] is the top row
    assert grid.height(0, 0) == pytest.approx(-16.0)
    assert grid.height(100, 0) == pytest.approx(-20.0)  # never below the bottom
    assert grid.height(-30, 130) == pytest.approx(-4.0)  # the edge value beyond


def test_the_seabed_distance_is_exact_for_its_surface():
    """Against a dense sampling of the surface: never farther than the nearest sample
    (it is the exact minimum), and within the sampling's half-diagonal of it."""
    for spec in (MOUNT, CANYON):
        sb = build_seabed(spec, 100, 100, -20, 0)
        rng = np.random.default_rng(0)
        p = rng.uniform([20, 20, -20], [80, 80, 0], (300, 3))
        d = sb.signed_distance(p[:, 0], p[:, 1], p[:, 2])
        xs = np.arange(0, 100, 0.05)
        gx, gy = np.meshgrid(xs, xs)
        surf = np.column_stack([gx.ravel(), gy.ravel(), sb.height(gx, gy).ravel()])
        near, _ = cKDTree(surf).query(p)
        assert (np.abs(d) <= near + 1e-12).all()
        assert (near - np.abs(d)).max() <= 0.05 * math.sqrt(2) / 2 + 1e-9
        below = p[:, 2] < sb.height(p[:, 0], p[:, 1])
        np.testing.assert_array_equal(d < 0, below)


def test_a_prism_distance_is_exact():
    from shapely.geometry import box

    pr = Prism(0, box(10, 10, 14, 12), -8.0, -4.0)
    d = pr.signed_distance([12, 12, 17, 17, 12], [11, 11, 11, 16, 11],
                           [-6, -3, -6, -2, -7.5])
    np.testing.assert_allclose(d, [-1.0, 1.0, 3.0, math.sqrt(9 + 16 + 4), -0.5])


def test_the_raster_holds_the_seabed_the_surface_and_the_prisms():
    obstacles = [NS(kind="circle", center=(30.0, 30.0), radius=4.0, velocity=None,
                    moving=False, z_min=-12.0, z_max=-6.0),
                 NS(kind="circle", center=(70.0, 30.0), radius=3.0, velocity=None,
                    moving=False)]
    sb = build_seabed(MOUNT, 100, 100, -20, 0)
    geo = build_geometry3d(obstacles, sb, 0.0)
    g = Grid3D.for_map(100, 100, 1.0, -20, 0, 1.0)
    r = rasterise3d(geo, g)
    iz = lambda z: g.layer(z)  # noqa: E731
    assert r.occ[iz(0.0)].all()  # the surface
    assert r.occ[iz(-7.0), 50, 50] and not r.occ[iz(-5.0), 50, 50]  # the summit
    assert r.occ[iz(-9.0), 30, 30] and not r.occ[iz(-14.0), 30, 30]  # the prism's extent
    assert r.occ[iz(-3.0), 30, 70] and r.occ[iz(-15.0), 30, 70]  # full height
    assert not r.occ[iz(-10.0), 90, 10]
    band = np.isfinite(r.sd)
    assert band.any() and (np.abs(r.sd[band]) <= math.sqrt(3) * g.res + 1e-9).all()
    assert geo.hit_index(50, 50, -7.0) == "seabed"
    assert geo.hit_index(30, 30, -9.0) == 0 and geo.hit_index(70, 30, -1.0) == 1
    assert geo.hit_index(10, 90, -10.0) is None
