"""Presenter mode (issue 18, point 4) in what a person sees on a projector: labels, the
palette, the camera on the vehicle, the notifications beside the panel, the read-out
of h, T_C and d at a clicked point, the legend, the barrier's d_clip line and the
inside-one-step view; and the compare view's labels and vehicles."""

from __future__ import annotations

import json
import re

import numpy as np

from tests.server.live.browser.test_live_defects import RUNS, _dismiss, _near, start_compare

BREAKS = (243, 94, 86)  # a rollout breaking the barrier, (240, 20, 20) as drawn on the map
WHOLE = 100.0 * 1.06  # the default camera's span on a 100 m map (layers.whole_span)


def _cam_px(live, x, y, cx, cy, span):
    """Screen pixel of world (x, y) for a top-down camera on (cx, cy) showing `span` m
    of map vertically (layers.camera_view)."""
    box = live.canvas_box()
    k = box["height"] / span
    return (box["x"] + box["width"] / 2 + (x - cx) * k,
            box["y"] + box["height"] / 2 - (y - cy) * k)


def _around(img, px, r):
    x, y = int(px[0]), int(px[1])
    return img[max(0, y - r):y + r, max(0, x - r):x + r].astype(int)


def _label_box(a):
    """Pixels of a label's pale box (viser draws a label on a translucent white box)."""
    return (a.min(axis=2) >= 200) & (np.ptp(a, axis=2) <= 40)


def _ink(a):
    """A label's dark glyph pixels inside its box's rows and columns."""
    box = _label_box(a)
    if box.sum() < 10:
        return 0
    ys, xs = np.nonzero(box)
    inner = a[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    return int((inner.max(axis=2) < 110).sum())


def _undo_notice(live):
    """Where a notification shows: "Nothing to undo." (World tab, Undo last edit)."""
    _dismiss(live)
    live.tab("World")
    live.page.get_by_role("button", name="Undo last edit").click()
    note = live.page.locator(".mantine-Notification-root", has_text="Nothing to undo")
    note.first.wait_for(timeout=10_000)
    live.page.wait_for_timeout(500)  # its entrance transition
    box = note.first.bounding_box()
    _dismiss(live)
    return box


def test_presenter_mode_from_the_address(live, server):
    # the landing page passes ?presenter=1&labels=2&zoom=3 to the tab's websocket
    live.page.route("**/*", lambda route: route.abort()
                    if f":{server['viser'].rsplit(':', 1)[1]}" in route.request.url
                    else route.continue_())
    live.page.goto(server["base"] + "/?presenter=1&labels=2&zoom=3")
    live.page.wait_for_function("() => document.getElementById('live').src")
    src = live.page.get_attribute("#live", "src")
    assert "presenter%3D1%26labels%3D2%26zoom%3D3" in src, src
    live.page.unroute("**/*")
    vport = server["viser"].rstrip("/").rsplit(":", 1)[1]
    live.open(f"{server['viser']}?fixedDpr=0.5&websocket=ws://127.0.0.1:{vport}/"
              "?presenter=1%26labels=2%26zoom=3")
    page = live.page
    live.tab("View")
    assert page.get_by_role("checkbox", name="Presenter mode").is_checked()
    assert page.get_by_role("checkbox", name="Follow the vehicle").is_checked()
    # the camera: 3x on the vehicle at the start (3, 10), kept inside the map
    span = WHOLE / 3
    cam = (0.625 * span, 0.5 * span, span)
    page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("presenter-start")
    b1 = _cam_px(live, 36.0, 16.0, *cam)  # obstacles[1], the static box, and its "#1"
    on_ink = _ink(_around(img, b1, 40))
    box = _around(img, _cam_px(live, 33.0, 18.5, *cam), 12)  # inside the box, off the label
    assert box.max(axis=2).mean() < 60, box.mean(axis=(0, 1))  # high contrast: near black
    canvas = live.canvas_box()
    assert _undo_notice(live)["x"] >= canvas["x"] + canvas["width"] - 5  # off the map
    # the camera follows the vehicle: once it is well inside the map, at the centre
    live.tab("Run")
    live.select("Speed", "10x")
    page.get_by_role("button", name="Play").click()
    live.poll(lambda: (s := live.state()) and s["x"] > 30 and s["y"] > 30, timeout=90,
              what="the vehicle in mid-map")
    page.get_by_role("button", name="Pause").click()
    live.poll(lambda: not live.state()["playing"], what="paused")
    _dismiss(live)
    page.wait_for_timeout(1500)
    s = live.state()
    img = live.pixels()
    live.shot("presenter-follow")
    centre = (canvas["x"] + canvas["width"] / 2, canvas["y"] + canvas["height"] / 2)
    veh = _around(img, centre, 30)
    assert _near(veh, (235, 0, 0), 60).sum() > 40, s  # the red arrowhead at the centre
    # presenter mode off: labels 1x, the plain palette, the whole map, notices on the map
    live.tab("View")
    page.get_by_role("checkbox", name="Presenter mode").uncheck()
    page.wait_for_timeout(2000)
    img = live.pixels()
    live.shot("presenter-off")
    off_ink = _ink(_around(img, live.to_px(36.0, 16.0), 25))
    assert on_ink > 40 and on_ink > 3 * off_ink, (on_ink, off_ink)  # legible, not a blur
    box = _around(img, live.to_px(33.0, 18.5), 4)
    assert box.max(axis=2).mean() > 70  # the plain grey
    assert not page.get_by_role("checkbox", name="Follow the vehicle").is_checked()
    assert _undo_notice(live)["x"] < canvas["x"] + 100  # back at the map's top left


def _readout(live):
    """The panel's read-out numbers: h, d_clip, T_C, d."""
    text = live.page.inner_text("body")
    m = re.search(r"barrier h = (-?[\d.]+) \(d_clip ([\d.]+) m\), arrival T_C = ([\d.-]+)"
                  r"(?: m)?, d = ([\d.-]+)", text)
    return None if m is None else [float(g) if g != "-" else None for g in m.groups()]


def _world_xy(live, img):
    """World coordinates of every pixel (default camera) of the image."""
    sc = live.scenario()
    W, H = sc["map"]["width"], sc["map"]["height"]
    box = live.canvas_box()
    k = box["height"] / (max(H, W / 1.25) * 1.06)
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    return (W / 2 + (xx - box["x"] - box["width"] / 2) / k,
            H / 2 - (yy - box["y"] - box["height"] / 2) / k)


def _obstacle_distance(sc, X, Y):
    """Distance (m) of each point to the nearest obstacle's true outline (0 inside)."""
    import shapely
    from shapely.geometry import Point, Polygon

    shapes = [Point(o["center"]).buffer(o["radius"], 64) if o["kind"] == "circle"
              else Polygon(o["points"]) for o in sc["obstacles"]]
    return shapely.distance(shapely.union_all(shapes), shapely.points(X, Y))


def _contour_px(a):
    """The d_clip line's dark pixels (CONTOUR, blended by the image's scaling): darker
    than any colour of the field, dimmed or not (viridis' darkest is (68, 1, 84))."""
    return a.astype(int).max(axis=2) < 70


def test_read_out_legend_and_the_barriers_clip_line(live):
    live.open()
    page = live.page
    live.tab("Run")
    page.get_by_role("button", name="Step").click()  # a scan: obstacles[1] is known
    live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="a step")
    # a click with the Select tool: h, T_C and d there, 4 m left of obstacles[1]
    live.tab("World")
    page.mouse.click(*live.to_px(26.0, 16.0))
    h, d_clip, tc, d = live.poll(lambda: _readout(live), what="the read-out")
    assert abs(d - 4.0) <= 0.5, d  # the box's left side is at x = 30
    assert abs(h * d_clip - d) <= 0.5 and 0 < h < 1  # h = d / d_clip in the band
    page.mouse.click(*live.to_px(70.0, 80.0))  # nearer the goal (97, 98)
    live.poll(lambda: (r := _readout(live)) and r[2] != tc, what="the second read-out")
    assert _readout(live)[2] < tc  # T_C falls towards the goal
    _dismiss(live)
    page.wait_for_timeout(1000)
    img = live.pixels()
    live.shot("read-out")
    label = _around(img, live.to_px(74.0, 82.0), 20)  # the label, up and right of it
    assert _label_box(label).sum() > 100
    # the legend says the world's numbers: the sonar ring after a change of its range
    live.tab("Run")
    sonar = page.get_by_label("sonar range (m)", exact=True)
    sonar.fill("25")
    sonar.press("Enter")
    live.tab("View")
    live.poll(lambda: "a ring of 25 m" in page.inner_text("body"), what="the legend")
    # the barrier's clip line: dark pixels in open water, away from every obstacle
    sc = live.scenario()
    X, Y = _world_xy(live, img)
    dist = _obstacle_distance(sc, X.ravel(), Y.ravel()).reshape(X.shape)
    W, H = sc["map"]["width"], sc["map"]["height"]
    open_water = (dist > 3.0) & (X > 2) & (X < W - 2) & (Y > 2) & (Y < H - 2) & \
        ~((X > 68) & (Y > 77) & (Y < 86))  # not the read-out's cross-hair and label
    assert (_contour_px(img) & open_water).sum() > 50
    # MPC-APFCBF: h is below 1 only within rho0 (one cell, 0.5 m) of an obstacle; the
    # line (two cells wide) shows that band around the known part of obstacles[1] (its
    # left side, x = 30)
    live.tab("Run")
    live.select("Planner", "mpc-apfcbf")
    page.get_by_role("button", name="Step").click()  # the planner's fields from this step
    live.tab("View")
    live.poll(lambda: "d_clip = 0.50 m" in page.inner_text("body"), timeout=30,
              what="the APF barrier's legend")
    page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("apf-barrier")
    strip = (X > 28.9) & (X < 29.6) & (Y > 13.0) & (Y < 19.0)  # 0.4 to 1.1 m from it
    assert _contour_px(img)[strip].mean() > 0.5
    assert (_contour_px(img) & open_water).sum() < 20  # no line far from obstacles


def test_compare_vehicles_nest_and_the_main_one_shows(live):
    start_compare(live)
    _dismiss(live)
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("compare-start")
    st = live.scenario()["start"]
    at = _around(img, live.to_px(st["x"] + 0.8, st["y"] + 0.8), 14)  # the arrowheads
    for col in RUNS:  # all three coincide at the start; each shows, run 1's around them
        # (a rim a pixel or two wide at this zoom: a clean clone's CI drew 13 pixels of
        # astar's, by the render's anti-aliasing)
        assert _near(at, col, 40).sum() > 8, col


def test_a_runs_end_notice_goes_on_reset(live, tmp_path):
    live.open()
    world = {"format": 1, "name": "short-hop", "map": {"width": 40, "height": 20,
                                                      "resolution": 0.5},
             "start": {"x": 5, "y": 10, "heading": 0.0},
             "goal": {"x": 20, "y": 10, "tolerance": 1.0},
             "sensing": {"mode": "global", "sonar_range": 30}, "obstacles": [],
             "planner": {"name": "mpc-fmcbf", "params": {}},
             "simulation": {"dt": 0.01, "max_time": 60.0, "seed": 0}}
    path = tmp_path / "short-hop.json"
    path.write_text(json.dumps(world))
    live.page.locator("input[type=file]").first.set_input_files(str(path))
    live.poll(lambda: live.scenario()["name"] == "short-hop", what="the upload")
    live.tab("Run")
    live.select("Speed", "10x")
    live.page.get_by_role("button", name="Play").click()
    note = live.page.locator(".mantine-Notification-root", has_text="Goal reached")
    live.poll(lambda: note.count() == 1 and note.first.is_visible(), timeout=60,
              what="the goal-reached notice")
    live.page.get_by_role("button", name="Reset").click()
    live.poll(lambda: note.count() == 0, what="the notice gone after Reset")
    assert live.state()["readouts"]["t"] == 0.0


def test_inside_one_step_draws_breaking_rollouts_thick_with_their_obstacle(live):
    live.open()
    live.tab("View")
    live.page.get_by_label("Sonar disk").uncheck()
    live.page.get_by_label("Trail").uncheck()
    live.tab("Run")
    live.page.get_by_label("Show candidate rollouts").check()
    live.page.get_by_role("button", name="Jump ahead to a barrier break").click()
    live.poll(lambda: "Steps found breaking the barrier" in live.page.inner_text("body"),
              timeout=90, what="a barrier break")
    _dismiss(live)
    box = live.canvas_box()
    panel = live.page.get_by_role("tab", name="World").bounding_box()["x"] - 10

    def canvas():
        return live.pixels()[int(box["y"]):int(box["y"] + box["height"]),
                             int(box["x"]):int(panel)].astype(int)
    a = live.poll(lambda: (c := canvas()) is not None and _near(c, BREAKS, 40).sum() > 400
                  and [c], timeout=20, what="thick red rollouts")[0]
    live.shot("inside-one-step-break")
    red = _near(a, BREAKS, 40)
    core = red[1:-1, 1:-1].copy()  # pixels whose 3 x 3 square is all red: a thick stroke
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            core &= red[1 + dy:red.shape[0] - 1 + dy, 1 + dx:red.shape[1] - 1 + dx]
    assert core.sum() > 50, core.sum()
    # the obstacle they break is on screen: its cells (orange once the sonar found them,
    # or dark) or its grey fill, somewhere in the zoomed view
    obstacle = _near(a, (235, 120, 35), 60) | _near(a, (62, 66, 78), 40) | \
        _near(a, (76, 81, 96), 40)
    assert obstacle.sum() > 200, obstacle.sum()
