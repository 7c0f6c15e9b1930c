"""The live view's defects found when tried as a new user would (issue 9), each checked in
what a person sees: pixels in a region of a screenshot, or what a control shows."""

from __future__ import annotations

import json
import math
from urllib.parse import parse_qs, urlsplit

import numpy as np

# colours as Chromium's software WebGL renders them (measured on screenshots)
SONAR_WHITE = (226, 226, 226)  # the white ring
SELECTED = (225, 205, 78)  # the selected obstacle's yellow mesh
DRAFT = (241, 143, 31)  # the orange draft
HIT = (250, 16, 20)  # the collision cross
RUNS = [(235, 50, 49), (40, 90, 216), (230, 184, 52)]  # runs 1, 2, 3
CHOSEN = (226, 226, 226)  # the chosen rollout, white


def _dismiss(live):
    for btn in live.page.locator(".mantine-Notification-closeButton").all():
        try:
            btn.click(timeout=1000)
        except Exception:
            pass


def _near(img, rgb, tol=40):
    return np.abs(img.astype(int) - np.array(rgb)).sum(axis=2) < tol


def _ring_count(live, img, cx, cy, radius_m, rgb, tol=40, band_px=4):
    """Pixels of colour `rgb` within `band_px` of the circle of `radius_m` around world
    (cx, cy)."""
    px, py = live.to_px(cx, cy)
    sc = live.scenario()
    k = live.canvas_box()["height"] / (max(sc["map"]["height"], sc["map"]["width"] / 1.25)
                                       * 1.06)
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    box = live.canvas_box()
    inside = (xx >= box["x"]) & (xx < box["x"] + box["width"])
    d = np.hypot(xx - px, yy - py)
    return int((_near(img, rgb, tol) & inside & (np.abs(d - radius_m * k) < band_px)).sum())


def _region(live, img, x, y, r_m):
    """The square of half-side r_m metres around world (x, y)."""
    px, py = live.to_px(x, y)
    sc = live.scenario()
    k = live.canvas_box()["height"] / (max(sc["map"]["height"], sc["map"]["width"] / 1.25)
                                       * 1.06)
    r = int(r_m * k)
    return img[max(0, int(py) - r):int(py) + r, max(0, int(px) - r):int(px) + r]


def _label_pixels(live, img, x, y, r_m=2.0):
    """Label-box pixels (viser draws labels on a translucent white box: (248, 251, 253) on
    water, (244, 242, 226) on the yellow field, (240, 233, 228) on an obstacle) around
    world (x, y)."""
    a = _region(live, img, x, y, r_m).astype(int)
    return int(((a.min(axis=2) >= 215) & (np.ptp(a, axis=2) <= 30)).sum())


def _reddish(a):
    """Pixels a person calls red (the candidates that break the barrier, blended)."""
    a = a.astype(int)
    return int(((a[..., 0] > 150) & (a[..., 0] - a[..., 1] > 60) &
                (a[..., 0] - a[..., 2] > 60)).sum())


def _play_until(live, t, speed="10x"):
    live.tab("Run")
    live.select("Speed", speed)
    live.page.get_by_role("button", name="Play").click()
    live.poll(lambda: live.state()["readouts"]["t"] > t, timeout=60, what=f"{t} s of run")
    live.page.get_by_role("button", name="Pause").click()
    live.poll(lambda: not live.state()["playing"], what="paused")


def test_sonar_ring_stays_on_the_vehicle_after_a_select_click(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    _play_until(live, 12.0)
    st = live.state()
    rng = live.scenario()["sensing"]["sonar_range"]
    live.tab("World")
    live.page.mouse.click(*live.to_px(90.0, 8.0))  # Select tool, a click on open water
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("sonar-after-select")
    on_vehicle = _ring_count(live, img, st["x"], st["y"], rng, SONAR_WHITE)
    at_origin = _ring_count(live, img, 0.0, 0.0, rng, SONAR_WHITE)
    assert on_vehicle > 150, on_vehicle  # a 3-pixel ring of radius ~240 px: ~1500 pixels
    assert on_vehicle > 4 * at_origin, (on_vehicle, at_origin)
    live.shot("sonar-after-select")


def test_a_selected_obstacle_is_highlighted_strongly(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.tab("World")
    live.page.mouse.click(*live.to_px(36.0, 16.0))  # obstacles[1], the static box
    live.poll(lambda: "obstacles[1]" in live.page.inner_text("body"), what="the selection")
    live.page.wait_for_timeout(800)
    img = live.pixels()
    live.shot("selected")
    assert _near(_region(live, img, 36.0, 16.0, 8.0), SELECTED, 40).sum() > 400
    live.page.mouse.click(*live.to_px(90.0, 8.0))
    live.poll(lambda: "Nothing selected" in live.page.inner_text("body"), what="unselect")
    live.page.wait_for_timeout(800)
    assert _near(_region(live, live.pixels(), 36.0, 16.0, 8.0), SELECTED, 40).sum() < 50


def test_a_circle_shows_its_radius_while_it_is_dragged_out(live):
    live.open()
    n = len(live.scenario()["obstacles"])
    live.select("Tool", "Circle")
    c, r = (62.0, 30.0), 6.0
    m = live.page.mouse
    m.move(*live.to_px(*c))
    m.down()
    for k in range(1, 11):
        m.move(*live.to_px(c[0] + r * k / 10, c[1]))
        live.page.wait_for_timeout(60)
    live.page.wait_for_timeout(800)
    img = live.pixels()
    live.shot("circle-preview")
    assert _ring_count(live, img, c[0], c[1], r, DRAFT, 40, 5) > 100
    # the radius label ("r = 6.0 m"): a white box just right of the rim
    assert _label_pixels(live, img, c[0] + r + 2.5, c[1]) > 40
    m.up()
    sc = live.poll(lambda: (s := live.scenario()) and len(s["obstacles"]) > n and s,
                   what="the circle")
    ob = sc["obstacles"][-1]
    assert ob["kind"] == "circle" and abs(ob["radius"] - r) < 0.6
    assert math.dist(ob["center"], c) < 0.6
    live.page.wait_for_timeout(800)
    assert _ring_count(live, live.pixels(), c[0], c[1], r, DRAFT, 40, 5) < 30  # draft gone


def test_play_and_pause_do_not_move_when_the_status_rewraps(live):
    live.open()
    live.tab("Run")
    before = live.page.get_by_role("button", name="Pause").bounding_box()
    live.page.get_by_role("button", name="Play").click()
    live.poll(lambda: "Running." in live.page.inner_text("body"), what="the running status")
    running = live.page.get_by_role("button", name="Pause").bounding_box()
    live.page.get_by_role("button", name="Pause").click()
    live.poll(lambda: "Paused at" in live.page.inner_text("body"), what="the paused status")
    paused = live.page.get_by_role("button", name="Pause").bounding_box()
    assert before == running == paused


def test_a_bad_upload_shows_only_the_refusal(live, tmp_path):
    live.open()
    bad = tmp_path / "bad.json"
    sc = live.scenario()
    sc["obstacles"][0]["radius"] = -1.0
    bad.write_text(json.dumps(sc))
    live.page.locator("input[type=file]").first.set_input_files(str(bad))
    live.poll(lambda: live.page.get_by_text("Upload refused").first.is_visible(),
              what="the refusal")
    live.page.wait_for_timeout(1500)
    assert not live.page.get_by_text("uploaded successfully").is_visible()
    assert "radius" in live.page.inner_text("body")


def test_obstacles_are_numbered_on_the_map_and_errors_name_them(live):
    live.open()
    live.page.wait_for_timeout(800)
    centres = [(25.0, 35.0), (77.0, 54.5)]  # obstacles[0] and [3]: "#0", "#3" on them
    img = live.pixels()
    assert all(_label_pixels(live, img, x, y) > 25 for x, y in centres)
    live.tab("View")
    live.page.get_by_label("Obstacle numbers").uncheck()
    live.page.wait_for_timeout(800)
    img = live.pixels()
    assert all(_label_pixels(live, img, x, y) < 10 for x, y in centres)
    live.tab("World")
    # a circle over the start is refused, the message says what is where
    st = live.scenario()["start"]
    live.select("Tool", "Circle")
    live.page.mouse.click(*live.to_px(st["x"], st["y"]))
    live.page.wait_for_timeout(200)
    live.page.mouse.click(*live.to_px(st["x"] + 2.5, st["y"]))
    text = live.poll(lambda: (t := live.page.inner_text("body")) and "Edit refused" in t
                     and t, what="the refusal")
    assert "start" in text


def test_velocity_boxes_are_labelled_and_a_saved_edit_is_renamed(live, tmp_path):
    live.open()
    live.page.mouse.click(*live.to_px(25.0, 35.0))  # obstacles[0]
    live.poll(lambda: "obstacles[0]" in live.page.inner_text("body"), what="the selection")
    vx = live.page.get_by_label("velocity x (m/s)", exact=True)
    vx.fill("0.3")
    vx.press("Enter")
    live.page.get_by_label("velocity y (m/s)", exact=True).fill("-0.1")
    live.page.get_by_role("button", name="Set velocity").click()
    ob = live.poll(lambda: (o := live.scenario()["obstacles"][0]).get("velocity") and o,
                   what="the velocity")
    assert ob["velocity"] == [0.3, -0.1]
    with live.page.expect_download(timeout=20_000) as dl:
        live.page.get_by_role("button", name="Save / download").click()
    assert dl.value.suggested_filename == "moving-obstacles-edited.json"
    path = tmp_path / "saved.json"
    dl.value.save_as(path)
    saved = json.loads(path.read_text())
    assert saved["name"] == "moving-obstacles-edited"
    assert "Edited in the live sandbox" in saved["description"]


def start_compare(live, planners=("astar", "mpc-dc")):
    """A fresh tab, no field layer, the runs of `planners` beside the main one."""
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.tab("Compare")
    for name in planners:
        live.page.get_by_label(name, exact=True).check()
    live.page.get_by_role("button", name="Apply (restarts the runs)").click()
    live.poll(lambda: len(live.state()["runs"]) == 1 + len(planners),
              what=f"{1 + len(planners)} runs")


def test_compare_mode_shows_every_path_and_marks_a_collision(live):
    start_compare(live)
    live.tab("Run")
    live.select("Speed", "10x")
    live.page.get_by_role("button", name="Play").click()
    st = live.poll(lambda: (s := live.state()) and (s["readouts"]["t"] > 40 or any(
        r["status"] == "collided" for r in s["runs"])) and s, timeout=90, what="a collision")
    live.page.get_by_role("button", name="Pause").click()
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("compare-collision")
    box = live.canvas_box()
    canvas = img[int(box["y"]):int(box["y"] + box["height"]),
                 int(box["x"]):int(box["x"] + box["width"])]
    for col in RUNS:  # nested stripes: every run's colour shows on the map
        assert _near(canvas, col, 40).sum() > 80, col
    hits = [r for r in live.state()["runs"] if r["status"] == "collided"]
    assert hits, "astar collides on moving-obstacles at t = 21.6 s"
    for r in hits:  # the cross where it hit
        assert _near(_region(live, img, r["x"], r["y"], 3.0), HIT, 40).sum() > 30
    live.shot("compare-collision")
    del st


def test_candidates_jump_to_a_barrier_break_and_the_stroke_goes_on_untick(live):
    live.open()
    live.tab("View")
    live.page.get_by_label("Sonar disk").uncheck()
    live.page.get_by_label("Obstacle numbers").uncheck()
    live.page.get_by_label("Trail").uncheck()  # the red trail would grow between shots
    live.tab("Run")
    live.page.get_by_role("button", name="Step").click()
    live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="a step")
    live.page.wait_for_timeout(800)
    _dismiss(live)
    panel = live.page.get_by_role("tab", name="World").bounding_box()["x"] - 10
    sc = live.scenario()
    (x0, y1), (x1, y0) = live.to_px(1.0, 1.0), live.to_px(sc["map"]["width"] - 1.0,
                                                          sc["map"]["height"] - 1.0)

    def whites():
        """Near-white pixels inside the map (at the default camera), left of the panel.
        Not the map's border: its anti-aliased edge is this grey too, and by hundreds of
        pixels more or less with the renderer's resolution (viser lowers it while
        frames are slow) and the camera's sub-pixel position after a zoom."""
        inner = live.pixels()[int(y0):int(y1), int(x0):int(min(x1, panel))]
        return int(_near(inner, CHOSEN, 20).sum())

    white0 = whites()
    live.page.get_by_label("Show candidate rollouts").check()
    live.poll(lambda: "candidate (u, r) rollouts" in live.page.inner_text("body"),
              what="the candidates' summary")
    live.page.wait_for_timeout(1000)
    _dismiss(live)
    box = live.canvas_box()

    def map_area():
        """The map left of the panel, without the vehicle (red too) at the view's centre:
        the zoomed view spans 12 m, the vehicle is 3 m long."""
        img = live.pixels()[int(box["y"]):int(box["y"] + box["height"]),
                            int(box["x"]):int(panel)].copy()
        yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
        k = box["height"] / 12.0
        img[np.hypot(xx - box["width"] / 2, yy - box["height"] / 2) < 1.8 * k] = 0
        return img

    red0 = _reddish(map_area())
    live.page.get_by_role("button", name="Jump ahead to a barrier break").click()
    live.poll(lambda: "Steps found breaking the barrier" in live.page.inner_text("body"),
              timeout=60, what="a step whose candidates break the barrier")
    _dismiss(live)
    # pixels, polled (the zoomed view and its rollouts arrive a few frames later)
    live.poll(lambda: (a := map_area()) is not None and _reddish(a) > red0 + 100
              and _near(a, CHOSEN, 20).sum() > 100, timeout=20,
              what="red rollouts and the white chosen one on the map")
    live.shot("barrier-break")
    live.shot("barrier-break")
    live.page.get_by_label("Show candidate rollouts").uncheck()
    _dismiss(live)
    try:
        live.poll(lambda: whites() < white0 + 60, timeout=20,
                  what="no chosen stroke left behind")
    finally:
        live.shot("after-untick")
    live.page.wait_for_timeout(1000)
    assert whites() < white0 + 60  # and it stays gone


def test_a_run_edited_midway_is_marked_in_the_table(live):
    live.open()
    live.tab("Run")
    live.page.get_by_role("button", name="Step").click()
    live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="a step")
    live.tab("World")
    live.select("Tool", "Circle")
    live.page.mouse.click(*live.to_px(60.0, 30.0))
    live.page.wait_for_timeout(200)
    live.page.mouse.click(*live.to_px(63.0, 30.0))
    live.poll(lambda: live.state()["runs"][0]["edited"], what="the run marked edited")
    live.tab("Compare")
    live.poll(lambda: "edited mid-run" in live.page.inner_text("body"), what="the mark")


def test_a_browser_without_a_gpu_gets_the_map_at_half_resolution(live, server):
    """Issue 9, live item 2: a software-rendered page redraws the whole canvas for every
    update; at half resolution it keeps up ~2x better (bench/bench_live.py)."""
    page = live.page
    page.goto(server["base"] + "/")
    page.wait_for_function("() => document.getElementById('live').src")
    src = urlsplit(page.get_attribute("#live", "src"))
    assert parse_qs(src.query)["fixedDpr"] == ["0.5"]  # beside the websocket's role path
    assert "draws WebGL in software" in page.inner_text("body")
    frame = page.frame_locator("iframe#live")
    frame.locator("canvas").first.wait_for(timeout=30_000)
    body = frame.locator("body")

    def map_canvas():  # the map's WebGL canvas: drawing-buffer and on-screen widths
        return body.evaluate("""b => Array.from(b.querySelectorAll('canvas'))
            .filter(c => c.dataset.engine)  /* three.js marks its canvas */
            .map(c => [c.width, c.getBoundingClientRect().width])[0]""")
    w, css = live.poll(lambda: (c := map_canvas()) and c[0] > 0 and c, what="the map")
    assert css > 300 and abs(w - css / 2) <= 2, (w, css)  # half the pixels a side
    page.get_by_role("link", name="Full resolution").click()
    page.wait_for_function("() => document.getElementById('live').src")
    assert "fixedDpr" not in page.get_attribute("#live", "src")
    assert "draws WebGL in software" not in page.inner_text("body")
