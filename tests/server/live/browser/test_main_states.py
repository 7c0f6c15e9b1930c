"""Screenshots of the main states: editing, running with the field, compare mode and the
inside-one-step view, each checked in pixels. With AUV_DOCS_SCREENSHOTS=1 they are also
written to docs/screenshots/ (the user guide's pictures)."""

from __future__ import annotations

import os
import shutil

import numpy as np

from tests.server.live.browser.conftest import ROOT, SHOTS
from tests.server.live.browser.test_live_defects import DRAFT, RUNS, _near, _region


def _dismiss(live):
    for btn in live.page.locator(".mantine-Notification-closeButton").all():
        try:
            btn.click(timeout=1000)
        except Exception:
            pass


def _keep(live, name):
    _dismiss(live)
    live.page.wait_for_timeout(300)
    live.shot(name)
    if os.environ.get("AUV_DOCS_SCREENSHOTS") == "1":
        dest = ROOT / "docs" / "screenshots"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(SHOTS / f"{name}.png", dest / f"{name}.png")


def _count(img, rgb, tol=40):
    return int((np.abs(img.astype(int) - np.array(rgb)).sum(axis=2) < tol).sum())


def test_editing_state(live):
    live.open()
    live.select("Tool", "Polygon")
    for x, y in [(60, 20), (75, 22), (72, 35), (66, 27), (58, 33)]:
        live.page.mouse.click(*live.to_px(x, y))
        live.page.wait_for_timeout(120)
    live.page.get_by_role("button", name="Close polygon").click()
    live.poll(lambda: live.scenario()["obstacles"][-1]["kind"] == "polygon", what="polygon")
    live.select("Tool", "Polygon")
    for x, y in [(20, 60), (30, 62), (28, 70)]:  # a polygon in progress
        live.page.mouse.click(*live.to_px(x, y))
        live.page.wait_for_timeout(120)
    live.page.wait_for_timeout(600)
    img = live.pixels()
    # the closed polygon is drawn as an obstacle (grey mesh, not water) inside its outline
    inside = _region(live, img, 66.0, 24.0, 1.5).reshape(-1, 3).astype(int)
    assert (np.abs(inside - np.array([205, 228, 244])).sum(axis=1) > 60).mean() > 0.8
    # the polygon in progress: its orange edges between the clicked vertices
    assert _near(_region(live, img, 25.0, 65.0, 7.0), DRAFT, 40).sum() > 60
    _keep(live, "editing")


def test_running_with_the_field(live):
    live.open()
    live.tab("Run")
    live.select("Speed", "5x")
    live.page.get_by_role("button", name="Play").click()
    live.poll(lambda: live.state()["readouts"]["t"] > 25.0, timeout=40, what="25 s of run")
    live.page.get_by_role("button", name="Pause").click()
    live.page.wait_for_timeout(800)
    img = live.pixels()
    assert _count(img, (253, 231, 37), 60) > 500  # viridis yellow: the barrier field layer
    _keep(live, "running-field")


def test_compare_mode(live):
    live.open()
    live.tab("Compare")
    from planner.planners.base import available

    names = available()
    extra = [n for n in ("mpc-apfcbf", "mpc-dc") if n in names] or \
        [n for n in names if n != "mpc-fmcbf"][:1]
    for name in extra:
        live.page.get_by_label(name, exact=True).check()
    live.page.get_by_role("button", name="Apply (restarts the runs)").click()
    live.tab("View")
    live.select("Field layer", "none")
    live.tab("Run")
    live.select("Speed", "10x")
    live.page.get_by_role("button", name="Play").click()
    live.poll(lambda: live.state()["readouts"]["t"] > 30.0, timeout=40, what="30 s of run")
    live.page.get_by_role("button", name="Pause").click()
    live.tab("Compare")
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    box = live.canvas_box()
    canvas = img[int(box["y"]):int(box["y"] + box["height"]),
                 int(box["x"]):int(box["x"] + box["width"])]
    for col in RUNS[:1 + len(extra)]:  # every run's path shows in its colour
        assert _near(canvas, col, 40).sum() > 80, col
    _keep(live, "compare")


def test_inside_one_step(live):
    """A step where some candidates break the barrier (found with the jump button): red
    and green rollouts both on the zoomed map."""
    from tests.server.live.browser.test_live_defects import _reddish

    live.open()
    live.tab("View")
    live.page.get_by_label("Trail").uncheck()
    live.tab("Run")
    live.page.get_by_role("button", name="Step").click()
    live.page.get_by_label("Show candidate rollouts").check()
    live.page.get_by_role("button", name="Jump ahead to a barrier break").click()
    live.poll(lambda: "Steps found breaking the barrier" in live.page.inner_text("body"),
              timeout=60, what="a step whose candidates break the barrier")
    live.page.wait_for_timeout(1500)
    _dismiss(live)
    img = live.pixels()
    box = live.canvas_box()
    panel = live.page.get_by_role("tab", name="World").bounding_box()["x"] - 10
    map_area = img[int(box["y"]):int(box["y"] + box["height"]), int(box["x"]):int(panel)]
    yy, xx = np.mgrid[0:map_area.shape[0], 0:map_area.shape[1]]
    k = box["height"] / 12.0  # the zoomed view spans 12 m; the red vehicle is 3 m long
    outside = np.hypot(xx - box["width"] / 2, yy - box["height"] / 2) > 1.8 * k
    fan = np.where(outside[..., None], map_area, 0)
    green = ((fan[..., 1].astype(int) - fan[..., 0] > 40) & (fan[..., 1] > 150)).sum()
    assert green > 200 and _reddish(fan) > 100, (green, _reddish(fan))
    _keep(live, "inside-one-step")
