"""The 3D sonar (issue 22): range, vertical aperture, the surface known from the start."""

import math
from types import SimpleNamespace as NS

import numpy as np

from planner.sensing.sonar3d import Sonar3D
from planner.world.geometry3d import build_geometry3d, rasterise3d
from planner.world.grid3d import Grid3D
from planner.world.seabed import build_seabed


def _raster():
    sb = build_seabed(NS(kind="flat", z=-16.0), 60, 60, -20, 0)
    tower = NS(kind="circle", center=(40.0, 30.0), radius=2.0, velocity=None, moving=False,
               z_min=-16.0, z_max=-2.0)
    g = Grid3D.for_map(60, 60, 1.0, -20, 0, 1.0)
    return g, rasterise3d(build_geometry3d([tower], sb, 0.0), g)


def test_the_aperture_limits_what_a_scan_reveals():
    g, r = _raster()
    narrow = Sonar3D(r, [], "local", 30.0, 1.0, vertical_aperture=0.2)
    sphere = Sonar3D(r, [], "local", 30.0, 1.0)
    top = g.layer(0.0)
    for s in (narrow, sphere):
        assert s.known.occ[top].all() and s.known.occ[0].all()  # the surface, the bottom
        assert not s.known.occ[1:top].any()
        assert s.scan(30.0, 30.0, -9.0, 0.0)
    iz = g.layer(-9.0)
    assert narrow.known.occ[iz, 30, 38]  # the tower, level with the vehicle, 8 m away
    assert not narrow.known.occ[g.layer(-16.0), 30, 30]  # the seabed 7 m below: outside
    assert sphere.known.occ[g.layer(-16.0), 30, 30]
    assert not sphere.known.occ[g.layer(-16.0), 30, 0]  # 30 m off, 7 m down: 30.8 m
    assert sphere.known.occ[g.layer(-16.0), 30, 2]  # 28 m off: 28.9 m
    # every revealed node lies within range and, for the narrow one, the aperture
    Xg, Yg, Zg = g.mesh()
    seen = narrow.known.occ & (Zg < 0) & (Zg > g.z0)  # (the surface, the bottom: known)
    dx, dy, dz = Xg[seen] - 30, Yg[seen] - 30, Zg[seen] + 9
    assert (dx ** 2 + dy ** 2 + dz ** 2 <= 900 + 1e-9).all()
    assert (np.abs(dz) <= math.tan(0.2) * np.hypot(dx, dy) + 1e-9).all()


def test_in_view_is_the_scans_rule():
    g, r = _raster()
    narrow = Sonar3D(r, [], "local", 30.0, 1.0, vertical_aperture=0.2)
    narrow.scan(30.0, 30.0, -9.0, 0.0)
    Xg, Yg, Zg = g.mesh()
    inner = (Zg < 0) & (Zg > g.z0)  # the layers the sonar reveals (not surface, bottom)
    view = narrow.in_view(Xg - 30, Yg - 30, Zg + 9) & r.occ
    np.testing.assert_array_equal(view & inner, narrow.known.occ & inner)
