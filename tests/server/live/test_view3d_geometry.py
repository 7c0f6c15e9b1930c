"""The 3D view's builders (server/live/layers3d/): the seabed mesh on the seabed's
heights, obstacles as closed solids at their heights, the sonar volume inside its
aperture, a thinned trail within its tolerance, the section's image standing on the
route, and the field layer's slice and section equal to the core's
`horizontal_slice` / `vertical_section` of the main run's barrier."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from planner.contract.scenario import load_scenario
from planner.world.grid3d import horizontal_slice, vertical_section
from planner.world.seabed import cached_seabed
from server.live.layers import ViewState
from server.live.layers3d import geometry as g3
from server.live.layers3d.field import FieldLayer3D, FieldView
from server.live.layers3d.runs import plan_points, run_points
from server.session.session import Session


def _seabed(sc):
    m, d = sc.map, sc.map.depth
    return cached_seabed(sc.seabed, m.width, m.height, d.bottom, d.top)


def test_the_seabed_mesh_stands_on_the_seabeds_heights_and_is_decimated_for_large_maps():
    sc = load_scenario("seamount")
    bed, m, d = _seabed(sc), sc.map, sc.map.depth
    v, f = g3.seabed_mesh(bed, m.width, m.height, m.resolution, d.bottom, max_side=101)
    assert len(v) == 101 * 101 and len(f) == 2 * 100 * 100  # the map's nodes, 1 m apart
    assert np.allclose(v[:, 2], np.maximum(bed.height(v[:, 0], v[:, 1]), d.bottom), atol=1e-4)
    assert v[:, 2].max() == pytest.approx(-6.0, abs=0.05)  # the summit, 4 m above the route
    assert f.max() == len(v) - 1
    # a big map: no side over the cap, the far edges kept
    v2, f2 = g3.seabed_mesh(bed, m.width, m.height, 0.25, d.bottom, max_side=41)
    xs = np.unique(v2[:, 0])
    assert len(xs) <= 42 and xs[0] == 0.0 and xs[-1] == m.width
    # upward faces: the normal of every triangle has a positive z
    a, b, c = (v2[f2[:, k]] for k in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()
    # the default: at most MAX_SEABED_SIDE a side (seamount's 101 nodes: every other one)
    v3, _ = g3.seabed_mesh(bed, m.width, m.height, m.resolution, d.bottom)
    assert len(np.unique(v3[:, 0])) == 51 <= g3.MAX_SEABED_SIDE


def test_an_obstacle_is_a_closed_prism_between_its_heights():
    poly = shapely.Polygon([(0, 0), (4, 0), (4, 1), (1, 1), (1, 3), (0, 3)])  # an L
    v, f = g3.prism_mesh(poly, -14.0, -10.0)
    assert set(np.round(v[:, 2], 6)) == {-14.0, -10.0}
    assert shapely.MultiPoint(v[:, :2]).within(poly.buffer(1e-9))

    def area(mask):
        tri = v[f[mask]]
        return 0.5 * np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])).sum(axis=0)

    top = (v[f][:, :, 2] == -10.0).all(axis=1)
    assert area(top)[2] == pytest.approx(poly.area)  # the lid covers the footprint
    walls = ~top & ~(v[f][:, :, 2] == -14.0).all(axis=1)
    assert np.linalg.norm(area(walls)[:2]) > 0  # and the walls stand
    # every edge is shared by two triangles: a closed surface
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = [sum(sorted([tuple(np.round(v[a], 6)), tuple(np.round(v[b], 6))]), ())
           for a, b in edges]
    _, counts = np.unique(np.array(key), axis=0, return_counts=True)
    assert (counts % 2 == 0).all()
    sc = load_scenario("seamount")
    d = sc.map.depth
    assert g3.obstacle_extent(sc.obstacles[0], d.bottom, d.top) == (-20.0, -8.0)


def test_the_sonar_wireframe_lies_on_the_range_within_the_aperture():
    segs = g3.sonar_wireframe(30.0, 0.6)
    pts = segs.reshape(-1, 3).astype(float)
    r = np.linalg.norm(pts, axis=1)
    far = pts[r > 1e-6]
    elev = np.arcsin(far[:, 2] / np.linalg.norm(far, axis=1))
    assert np.abs(elev).max() == pytest.approx(0.6, abs=1e-5)
    assert (r <= 30.0 + 1e-4).all() and r.max() == pytest.approx(30.0, abs=1e-4)
    sphere = g3.sonar_wireframe(30.0, math.pi / 2).reshape(-1, 3)
    assert np.allclose(np.linalg.norm(sphere, axis=1), 30.0, atol=1e-4)  # no cone


def test_a_thinned_trail_stays_within_its_tolerance():
    t = np.linspace(0, 20, 800)
    p = np.column_stack([t, 3 * np.sin(t / 3), -10 + np.cos(t)])
    q = g3.thin(p, 0.1)
    assert len(q) < 200 and (q[0] == p[0]).all() and (q[-1] == p[-1]).all()
    # every original point within 0.1 m of the thinned polyline
    a, b = q[:-1], q[1:]
    ab = b - a
    rel = p[:, None, :] - a[None]
    s = np.clip((rel * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    d = np.linalg.norm(rel - s[..., None] * ab, axis=-1).min(axis=1)
    assert d.max() <= 0.1 + 1e-9


def _rotate(wxyz, v):
    w, x, y, z = wxyz
    u = np.array([x, y, z])
    v = np.asarray(v, float)
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_the_sections_image_stands_upright_on_the_route():
    xy = np.array([[5.0, 5.0], [95.0, 80.0]])
    (cx, cy, cz), wxyz, w, h = g3.section_pose(xy, -20.0, 0.0)
    centre = np.array([cx, cy, cz])
    # image-local (x right, y up) corners: row 0 (-h/2) at the bottom, column 0 at xy[0]
    assert np.allclose(centre + _rotate(wxyz, [-w / 2, -h / 2, 0]), [5, 5, -20], atol=1e-9)
    assert np.allclose(centre + _rotate(wxyz, [w / 2, h / 2, 0]), [95, 80, 0], atol=1e-9)


class _Node:
    def __init__(self, image, position, wxyz):
        self.image, self.position, self.wxyz, self.visible = image, position, wxyz, True

    def remove(self):
        pass


class _Scene:
    def __init__(self):
        self.images = []

    def add_image(self, name, image, w, h, position, wxyz, **_):
        self.images.append(_Node(image, position, wxyz))
        return self.images[-1]


def test_the_field_layer_shows_the_cores_slice_at_the_vehicles_depth_and_its_section():
    s = Session(load_scenario("seamount"), trusted=True)
    try:
        for _ in range(3):
            s.runs.step_once()
        fr = s.frame(field=True, arrival=False)
        snap, z = fr.field, fr.main.z
        assert z == pytest.approx(s.runs.main.sim.depth_state.z)
        scene = _Scene()
        layer = FieldLayer3D(scene, ViewState(), clock=lambda: 100.0)
        assert layer.update(fr)
        want = horizontal_slice(snap.barrier, snap.grid, z)
        assert np.array_equal(layer.shown, want)
        assert np.array_equal(scene.images[-1].image, g3.field_rgb(want))
        assert scene.images[-1].position == (50.0, 50.0, z)
        layer.set_mode(FieldView.SECTION)
        assert layer.wants_field(fr)  # a new mode asks for the field again
        assert layer.update(fr)
        sc = fr.scenario
        _, _, sect = vertical_section(snap.barrier, snap.grid,
                                      [[sc.start.x, sc.start.y], [sc.goal.x, sc.goal.y]])
        assert np.array_equal(layer.shown, sect) and sect.shape[0] == snap.grid.shape[0]
        assert not layer.wants_field(fr)  # nothing changed since: no new snapshot
        # the frame's trail and horizon carry the run's heights
        tr = s.runs.main.sim.trajectory
        assert np.allclose(run_points(fr.main)[:, 2], tr.z)
        pred = s.runs.main.last.decision.predicted
        assert np.allclose(plan_points(fr.main), pred[:, [0, 1, 3]])
    finally:
        s.close()
