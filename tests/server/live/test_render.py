"""Drawing helpers of the live view: triangulation, colour map, ground image."""

from __future__ import annotations

import math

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
    assert param_range(MPCParams, "Q") == (0.0, None, 1.0)  # no upper bound: none given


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


class _Node:
    def __init__(self, name, image, **kw):
        self.name, self.image, self.kw, self.removed = name, image, kw, False

    def on_drag(self, _button):
        return lambda fn: fn

    def remove(self):
        self.removed = True


class _Scene:
    """Records the image nodes a layer adds and the images it sets on them."""

    def __init__(self):
        self.nodes = []

    def add_image(self, name, image, **kw):
        self.nodes.append(_Node(name, image, **kw))
        return self.nodes[-1]


def test_a_large_field_is_sent_as_tiles_and_only_the_changed_ones_again():
    from planner.contract.scenario import loads_scenario
    from server.live.layers import ViewState
    from server.live.layers.field import FieldLayer
    from server.session.session import Session, SessionLimits

    sc = loads_scenario(
        '{"format": 1, "map": {"width": 300, "height": 300, "resolution": 0.5},'
        ' "start": {"x": 40, "y": 40, "heading": 0.8},'
        ' "goal": {"x": 260, "y": 260, "tolerance": 1.0},'
        ' "sensing": {"mode": "local", "sonar_range": 30},'
        ' "obstacles": [{"kind": "circle", "center": [150, 150], "radius": 20}],'
        ' "planner": {"name": "mpc-fmcbf", "params": {}},'
        ' "simulation": {"dt": 0.01, "max_time": 200.0, "seed": 0}}')
    s = Session(sc, SessionLimits(max_grid_nodes=400_000))
    try:
        scene = _Scene()
        layer = FieldLayer(scene, ViewState(), None, lambda kind, vr: None)
        fr = s.frame(field=True)
        assert layer.update(fr)
        # 601 x 601 nodes -> 301 x 301 pixels (<= 512 a side) in 3 x 3 tiles
        assert len(scene.nodes) == 9 and layer.tiles_sent == 9
        px = 300.0 / 301
        for rows, cols, node in layer.tiles:
            h, w = node.image.shape[:2]
            assert h <= render.TILE_PX and w <= render.TILE_PX
            # placed where its pixels lie on the map
            assert node.kw["position"][0] == pytest.approx((cols.start + cols.stop) / 2 * px)
            assert node.kw["position"][1] == pytest.approx((rows.start + rows.stop) / 2 * px)
            assert node.kw["render_width"] == pytest.approx(w * px)

        def tiles_make_the_whole_image(fr) -> None:
            whole = np.zeros((301, 301, 3), np.uint8)
            for rows, cols, node in layer.tiles:
                whole[rows, cols] = node.image
            h = render.pool(fr.field.barrier, 2, "min")
            full = render.ground_image(render.pool(fr.occ, 2, "any"),
                                       render.pool(fr.field.known, 2, "any"),
                                       render.pool(layer._seen, 2, "any"), h,
                                       render.field_range("h", h))
            assert np.array_equal(whole, full)

        tiles_make_the_whole_image(fr)
        sent = [layer.tiles_sent]
        for _ in range(6):  # the vehicle moves: its sonar disk sweeps new water
            for _ in range(3):
                s.step_once()
            layer._time = 0.0  # past the layer's rate limit
            fr = s.frame(field=True)
            layer.update(fr)
            tiles_make_the_whole_image(fr)  # whether all tiles or a few were redrawn
            sent.append(layer.tiles_sent)
        # only the tiles around the vehicle (at 40, 40: the corner tiles) were re-sent
        assert all(0 <= b - a < 9 for a, b in zip(sent[:-1], sent[1:], strict=True))
        assert sent[-1] > 9
    finally:
        s.close()


def test_pooling_keeps_minimum_and_any_and_ignores_nan():
    a = np.array([[1.0, np.nan, 3.0], [4.0, 0.5, np.nan], [np.nan, np.nan, 2.0]])
    assert np.array_equal(render.pool(a, 2, "min"), np.array([[0.5, 3.0], [np.nan, 2.0]]),
                          equal_nan=True)
    m = np.zeros((5, 5), bool)
    m[4, 4] = True
    assert render.pool(m, 2, "any").tolist() == [[False] * 3, [False] * 3,
                                                 [False, False, True]]


def test_any_start_heading_fits_the_slider():
    from server.live.panel import heading_deg

    # archipelago-500m starts at 5.629 rad: the view could not open it (slider refused)
    assert heading_deg(5.629) == pytest.approx(-37.5, abs=0.1)
    assert heading_deg(math.pi / 2) == 90.0 and heading_deg(-3 * math.pi) == -180.0


def test_drawn_curves_stay_within_the_tolerance_with_fewer_segments():
    """Software WebGL pays for every line segment a redraw: circles, outlines and trails
    are drawn with just enough chords, none further than `tol` from the true shape."""
    from shapely.geometry import LineString, Point

    from planner.contract.scenario import load_scenario

    tol = 0.03
    ring = render.ring_segments(5.0, tol=tol)
    assert 8 <= len(ring) < 72
    r = np.hypot(ring[:, :, 0], ring[:, :, 1])
    assert np.allclose(r, 5.0)  # the chords' ends lie on the circle
    mid = np.hypot(*ring[:, :, :2].mean(axis=1).T)
    assert (5.0 - mid).max() <= tol  # and their middles within tol of it
    assert len(render.ring_segments(5.0)) == 72  # no tolerance: as before

    sc = load_scenario("moving-obstacles")
    from planner.world.geometry import obstacle_geometry

    for o in sc.obstacles:
        g = obstacle_geometry(o)
        s = render.obstacle_outline(o, g, tol=tol)
        assert len(s) <= len(render.outline_segments(g))
        pts = s[:, :, :2].reshape(-1, 2)
        assert max(g.exterior.distance(Point(p)) for p in pts) <= tol + 1e-6
        assert max(LineString(s[:, :, :2].reshape(-1, 2)).distance(Point(p))
                   for p in g.exterior.coords) <= tol + 1e-6  # no corner cut off

    t = np.linspace(0, 20, 201)
    trail = np.column_stack([t, 0.5 * np.sin(t / 3)])  # a gentle curve, 0.1 m apart
    s = render.polyline_segments(trail, tol=tol)
    assert len(s) < len(trail) // 4
    assert np.allclose(s[0, 0, :2], trail[0]) and np.allclose(s[-1, 1, :2], trail[-1])
    line = LineString(s[:, :, :2].reshape(-1, 2))
    assert max(line.distance(Point(p)) for p in trail) <= tol + 1e-5


class _Recorder:
    """A stand-in viser scene that keeps the points of every line-segments node."""

    def __init__(self):
        self.lines: dict[str, np.ndarray] = {}

    def __getattr__(self, name):
        if not name.startswith("add_"):
            raise AttributeError(name)

        def add(node, *a, **kw):
            if name == "add_line_segments":
                self.lines[node] = np.asarray(a[0] if a else kw["points"])
            return _Handle()
        return add


class _Handle:
    def __setattr__(self, key, value):
        object.__setattr__(self, key, value)

    def on_drag(self, *_):
        return lambda f: f

    def remove(self):
        pass


def test_obstacle_outlines_follow_the_circles_and_are_redrawn_finer_when_zoomed():
    from planner.contract.scenario import load_scenario
    from server.live.layers import ViewState, draw_tol
    from server.live.layers.world import WorldLayer
    from server.session.session import Session

    sc = load_scenario("moving-obstacles")
    fr = Session(sc).frame()
    state = ViewState()
    scene = _Recorder()
    layer = WorldLayer(scene, state, lambda i: None, lambda k: None)
    layer.update(fr)
    tol = draw_tol(fr, state)
    assert 0 < tol < 0.1  # half a screen pixel of a 100 m map
    circles = [(i, o) for i, o in enumerate(sc.obstacles) if o.kind == "circle"]
    assert circles
    coarse = {}
    for i, o in circles:
        s = scene.lines[f"/obst/{i}/outline"]
        c = np.asarray(o.center)
        ends = np.hypot(*(s[:, :, :2] - c).reshape(-1, 2).T)
        mids = np.hypot(*(s[:, :, :2].mean(axis=1) - c).T)
        assert np.allclose(ends, o.radius, atol=1e-4)
        assert (o.radius - mids).max() <= tol + 1e-6
        coarse[i] = len(s)
    state.show_candidates = True  # the inside-one-step view zooms onto the vehicle
    assert draw_tol(fr, state) < tol / 4
    layer.update(fr)
    for i, _ in circles:
        assert len(scene.lines[f"/obst/{i}/outline"]) > coarse[i]
