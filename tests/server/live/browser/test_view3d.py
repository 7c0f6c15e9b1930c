"""The 3D live view (issue 22, point 5) in headless Chromium, on pixels: `serve
--scenario seamount` opens in 3D; the seabed mesh is drawn; the top-down preset shows
the world from above (the goal's ball where its x, y projects); playing moves the
vehicle and its trail; switching the field between the slice and the section changes
the field's pixels. `AUV_DOCS_SCREENSHOTS=1` also writes docs/screenshots/depth-*.png."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from tests.helpers.serve import Serve
from tests.server.live.browser.conftest import ROOT, VIEWPORT, Live

FOV_DEG = 16.0  # server/live/camera.py
DOCS = os.environ.get("AUV_DOCS_SCREENSHOTS") == "1"


@pytest.fixture(scope="module")
def server3d(sync_api, tmp_path_factory):
    srv = Serve(["--scenario", "seamount"],
                env={"AUV_DATA_DIR": str(tmp_path_factory.mktemp("data")), "AUV_WORKERS": "1"})
    yield {"base": srv.base, "viser": srv.viser, "proc": srv.proc}
    srv.stop()


@pytest.fixture
def live3d(browser, server3d):
    ctx = browser.new_context(viewport=VIEWPORT)
    lv = Live(ctx.new_page(), server3d)
    # software WebGL at half resolution, as the landing page opens it for such a browser
    lv.page.goto(server3d["viser"] + "?fixedDpr=0.5")
    lv.page.wait_for_selector("canvas", timeout=30_000)
    m = lv.poll(lambda: __import__("re").search(r"session ([0-9a-f]{8})",
                                                lv.page.inner_text("body")),
                timeout=30, what="the session")
    lv.id = m.group(1)
    deadline = time.time() + 8  # viser's software-WebGL notice covers the map's corner
    while time.time() < deadline and \
            not lv.page.locator(".mantine-Notification-closeButton").count():
        time.sleep(0.3)
    for btn in lv.page.locator(".mantine-Notification-closeButton").all():
        try:
            btn.click(timeout=5000)
        except Exception:  # gone meanwhile, or a busy page: it only hides a corner
            pass
    yield lv
    ctx.close()


def canvas(lv: Live) -> np.ndarray:
    b = lv.canvas_box()
    img = lv.pixels().astype(int)
    return img[int(b["y"]):int(b["y"] + b["height"]), int(b["x"]):int(b["x"] + b["width"])]


def sand(img: np.ndarray) -> np.ndarray:
    """The seabed's colour (176, 150, 108) as lit: warm, not saturated, not white."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > b + 30) & (g > b + 15) & (r < 235) & (np.abs(r - g) < 50) & (r > 90)


def red(img: np.ndarray) -> np.ndarray:
    return (img[..., 0] > 150) & (img[..., 1] < 100) & (img[..., 2] < 100)


def top_down_px(lv: Live, x: float, y: float, z: float) -> tuple[float, float]:
    """Canvas pixel of world (x, y, z) under the top-down preset (server/live/view3d.py:
    the 2D camera's span, looking down at the surface from `dist` above it)."""
    sc = lv.scenario()
    W, H = sc["map"]["width"], sc["map"]["height"]
    top = sc["map"]["depth"]["top"]
    b = lv.canvas_box()
    span = max(H, W / 1.25) * 1.06
    dist = span / (2 * math.tan(math.radians(FOV_DEG) / 2))
    k = b["height"] / span * dist / (dist + top - z)  # nearer the camera, larger
    return b["width"] / 2 + (x - W / 2) * k, b["height"] / 2 - (y - H / 2) * k


def choose_field(lv: Live, option: str) -> None:
    lv.page.get_by_role("combobox", name="Field (3D)").scroll_into_view_if_needed()
    lv.select("Field (3D)", option)


def camera(lv: Live, preset: str) -> None:
    btn = lv.page.get_by_role("button", name=preset, exact=True)
    btn.scroll_into_view_if_needed()
    btn.click()


def settled(lv: Live, what: str, timeout: float = 30.0) -> np.ndarray:
    """The canvas once two screenshots 0.5 s apart agree (the page has drawn the last
    update)."""
    prev = canvas(lv)
    deadline = time.time() + timeout
    while time.time() < deadline:
        time.sleep(0.5)
        now = canvas(lv)
        if (np.abs(now - prev).sum(axis=2) > 30).mean() < 0.001:
            return now
        prev = now
    raise AssertionError(f"the page never settled: {what}")


def changed_from(lv: Live, ref: np.ndarray, what: str, timeout: float = 30.0) -> np.ndarray:
    """The settled canvas once over 5 % of its pixels differ from `ref`."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        img = settled(lv, what)
        if (np.abs(img - ref).sum(axis=2) > 60).mean() > 0.05:
            return img
    raise AssertionError(f"timed out waiting for {what}")


def test_seamount_from_above_the_seabed_drawn_and_the_goal_where_it_projects(live3d):
    lv = live3d
    assert lv.scenario()["name"] == "seamount"
    choose_field(lv, "none")
    camera(lv, "Top-down")
    sc = lv.scenario()
    g = sc["goal"]
    gx, gy = top_down_px(lv, g["x"], g["y"], g["z"])

    def goal_seen():
        img = canvas(lv)
        win = red(img[int(gy) - 40:int(gy) + 40, int(gx) - 40:int(gx) + 40])
        return win.sum() > 20 and sand(img).mean() > 0.3

    lv.poll(goal_seen, timeout=40, what="the seabed and the goal from above")
    img = settled(lv, "top-down")
    # the seabed fills the map's square, the background beyond it is not sand
    (x0, y1), (x1, y0) = top_down_px(lv, 10, 10, -20), top_down_px(lv, 90, 90, -20)
    inside = sand(img[int(y0):int(y1), int(x0):int(x1)]).mean()
    assert inside > 0.6, inside
    ex, ey = top_down_px(lv, -3, 50, 0)  # 3 m west of the map: background
    assert not sand(img[int(ey) - 5:int(ey) + 5, int(ex) - 5:int(ex) + 5]).any()
    # the goal's ball where (x, y, z) projects from straight above
    win = red(img[int(gy) - 40:int(gy) + 40, int(gx) - 40:int(gx) + 40])
    ys, xs = np.nonzero(win)
    cy, cx = ys.mean() + int(gy) - 40, xs.mean() + int(gx) - 40
    assert math.hypot(cx - gx, cy - gy) < 6.0, (cx, cy, gx, gy)
    if DOCS:
        lv.page.screenshot(path=str(ROOT / "docs/screenshots/depth-top-down.png"))

    # editing from above: a circle drawn on the surface, then given a height by number
    b = lv.canvas_box()

    def click(x, y):
        px, py = top_down_px(lv, x, y, sc["map"]["depth"]["top"])
        lv.page.mouse.click(b["x"] + px, b["y"] + py)

    n = len(sc["obstacles"])
    lv.tab("World")
    lv.select("Tool", "Circle")
    click(70.0, 70.0)
    lv.page.wait_for_timeout(200)
    click(74.0, 70.0)
    lv.poll(lambda: len(lv.scenario()["obstacles"]) == n + 1, what="the circle")
    new = lv.scenario()["obstacles"][n]
    assert abs(new["center"][0] - 70.0) < 1.0 and abs(new["center"][1] - 70.0) < 1.0
    assert "z_min" not in new and "z_max" not in new  # seabed to surface
    lv.select("Tool", "Select / drag")
    click(70.0, 70.0)
    lv.poll(lambda: f"obstacles[{n}]" in lv.page.inner_text("body"), what="selected")
    for label, value in (("Obstacle z_min (m)", "-15"), ("Obstacle z_max (m)", "-11")):
        box = lv.page.get_by_label(label, exact=True)
        box.scroll_into_view_if_needed()
        box.fill(value)
        box.press("Enter")
    lv.page.get_by_role("button", name="Set the selected obstacle's height").click()
    lv.poll(lambda: lv.scenario()["obstacles"][n].get("z_max") == -11.0, what="the height")
    assert lv.scenario()["obstacles"][n]["z_min"] == -15.0


def test_playing_moves_the_vehicle_and_the_slice_and_section_differ(live3d):
    lv = live3d
    camera(lv, "Oblique")
    choose_field(lv, "none")
    before = settled(lv, "the oblique view")
    assert sand(before).mean() > 0.05  # the seabed seen from the side
    lv.page.get_by_role("button", name="Play").click()
    lv.poll(lambda: lv.state()["runs"][0]["k"] >= 5, timeout=60, what="5 steps")
    a = canvas(lv)
    lv.poll(lambda: lv.state()["runs"][0]["k"] >= 25, timeout=60, what="25 steps")
    b = canvas(lv)
    moved = (np.abs(a - b).sum(axis=2) > 60).sum()
    assert moved > 150, moved  # the vehicle, its trail, its horizon and sonar moved
    st = lv.state()
    assert st["trail_len"] > 25 and st["readouts"]["z"] is not None
    lv.page.get_by_role("button", name="Pause").click()
    lv.poll(lambda: not lv.state()["playing"], what="paused")
    if DOCS:
        time.sleep(1.0)
        lv.page.screenshot(path=str(ROOT / "docs/screenshots/depth-oblique.png"))
    choose_field(lv, "slice at the vehicle's depth")
    sl = changed_from(lv, before, "the slice drawn")
    if DOCS:
        lv.page.screenshot(path=str(ROOT / "docs/screenshots/depth-slice.png"))
    choose_field(lv, "section along the route")
    se = changed_from(lv, sl, "the section drawn")
    # the slice's plane spans the map; the section stands on the start-goal line: where
    # the slice was, the section's view shows the seabed again
    assert sand(se).mean() > sand(sl).mean() + 0.02
    if DOCS:
        lv.page.screenshot(path=str(ROOT / "docs/screenshots/depth-section.png"))
