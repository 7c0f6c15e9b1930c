"""Drawing helpers of the live view: triangulation, colour map, ground image."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from server.live import render


def test_concave_polygon_is_triangulated_inside_the_shape():
    pts = [(0, 0), (10, 0), (10, 10), (5, 3), (0, 10)]  # a deep notch
    poly = Polygon(pts)
    v, f = render.triangulate(poly)
    area = 0.0
    for tri in v[f][:, :, :2]:
        t = Polygon(tri)
        assert poly.buffer(1e-9).contains(t)
        area += t.area
    assert abs(area - poly.area) < 1e-6


def test_faces_point_up():
    v, f = render.triangulate(Polygon([(0, 0), (0, 4), (4, 4), (4, 0)]))  # clockwise input
    for a, b, c in v[f][:, :, :2]:
        assert (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0


def test_ground_image_marks_obstacles_known_cells_and_unseen_water():
    occ = np.zeros((5, 6), bool)
    occ[2, 2] = occ[3, 3] = True
    known = np.zeros_like(occ)
    known[2, 2] = True
    seen = np.zeros_like(occ)
    seen[:, :3] = True
    img = render.ground_image(occ, known, seen)
    assert img.shape == (5, 6, 3)
    assert (img[2, 2] == render.KNOWN).all()
    assert (img[3, 3] == render.OBSTACLE).all()
    assert img[0, 5].sum() < img[0, 0].sum()  # unseen water is dimmed


def test_colour_map_is_viridis_from_dark_to_yellow():
    rgb = render.colourise(np.array([0.0, 1.0]), 0.0, 1.0)
    assert rgb[0].sum() < rgb[1].sum()
    assert rgb[1][0] > 200 and rgb[1][1] > 200  # yellow end


def test_disk_mask_marks_nodes_within_range():
    m = render.disk_mask((21, 21), 1.0, 10.0, 10.0, 3.0)
    assert m[10, 10] and m[10, 13] and not m[10, 14]


def test_widget_ranges_are_the_parameters_own_bounds():
    from planner.planners.mpc import MPCParams
    from server.live.panel import param_range

    assert param_range(MPCParams, "horizon") == (1, 500, 1)
    lo, hi, step = param_range(MPCParams, "gamma")
    assert hi == pytest.approx(1.0) and 0 < lo <= step
    assert param_range(MPCParams, "u_max")[1] == pytest.approx(50.0)


def test_a_large_map_is_sent_no_larger_than_the_screen_needs():
    assert render.image_stride((1001, 1001)) == 2
    assert render.image_stride((201, 201)) == 1
    occ = np.zeros((1001, 1001), bool)
    occ[500, 500] = True  # one obstacle cell survives the downsampling
    small = render.pool(occ, 2, "any")
    assert small.shape == (501, 501) and small.sum() == 1
    h = np.ones((1001, 1001))
    h[10, 10] = 0.0  # the barrier's low values are kept (min)
    assert render.pool(h, 2, "min").min() == 0.0
