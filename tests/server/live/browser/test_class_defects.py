"""The live view's defects found trying the sandbox as a teacher would (issue 18, point
8), each checked in what a person sees: pixels in a region of a screenshot, what a
control shows, or what the page asks the network for."""

from __future__ import annotations

import math

import numpy as np

from tests.server.live.browser.test_live_defects import RUNS, SELECTED, _dismiss, _near, _region


def _drag(live, a, b, steps=15, pause=40):
    m = live.page.mouse
    x0, y0 = live.to_px(*a)
    x1, y1 = live.to_px(*b)
    m.move(x0, y0)
    m.down()
    for k in range(1, steps + 1):
        m.move(x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps)
        live.page.wait_for_timeout(pause)
    m.up()


def _dark(a):
    """An obstacle's grey fill (76, 81, 96) or its outline, not water (dimmed (153, 166,
    175) or seen (205, 228, 244)) nor the selection's yellow."""
    return int((a.astype(int).max(axis=2) < 120).sum())


def _yellow(a):
    return int(_near(a, SELECTED, 60).sum())


def test_a_dragged_obstacle_is_drawn_where_it_went_and_leaves_no_phantom(live):
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.page.get_by_label("Obstacle numbers").uncheck()
    live.tab("World")
    live.page.wait_for_timeout(800)
    before = live.scenario()["obstacles"][4]["points"]
    _drag(live, (60.0, 87.5), (75.0, 87.5))  # obstacles[4], the box at x 55-65, by 15 m
    live.poll(lambda: live.scenario()["obstacles"][4]["points"] != before, what="the move")
    pts = np.array(live.scenario()["obstacles"][4]["points"])
    assert abs(pts[:, 0].mean() - 75.0) < 1.0
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("drag-obstacle-4")
    at_new, at_double = _region(live, img, 75.0, 87.5, 2.0), _region(live, img, 90.0, 87.5, 4.0)
    assert _yellow(at_new) > 100, _yellow(at_new)  # selected, where it is in the world
    assert _yellow(at_double) + _dark(at_double) < 10  # not drawn moved twice
    live.page.mouse.click(*live.to_px(90.0, 8.0))  # deselect: a click on open water
    live.poll(lambda: "Nothing selected" in live.page.inner_text("body"), what="deselect")
    live.page.wait_for_timeout(1500)
    img = live.pixels()
    live.shot("drag-obstacle-4-deselected")
    assert _dark(_region(live, img, 75.0, 87.5, 2.0)) > 100  # grey again
    for x in (60.0, 75.0, 90.0):  # no yellow left; nothing where it was or was drawn
        assert _yellow(_region(live, img, x, 87.5, 5.0)) < 10, x
    for x in (60.0, 90.0):
        assert _dark(_region(live, img, x, 87.5, 5.0)) < 10, x


START, GOAL = (37, 168, 65), (215, 60, 60)  # the start and goal discs on the map


def _poll_pixels(live, ok, what, timeout=20.0):
    """The first screenshot for which ok(img) holds (polled)."""
    box = []
    live.poll(lambda: ok(img := live.pixels()) and not box.append(img) or bool(box),
              timeout=timeout, what=what)
    return box[0]


def _disc(live, img, x, y, rgb, r_m=1.0):
    return int(_near(_region(live, img, x, y, r_m), rgb, 60).sum())


def test_a_world_whose_only_raster_is_erased_still_draws_and_plays(live):
    """Brush one dot, erase it: the world keeps a raster obstacle with no cells (as the
    Real coast form's default box, all water, gives); it and a world with no obstacles
    at all are drawn, and a run plays on screen."""
    live.open()
    live.tab("View")
    live.select("Field layer", "none")
    live.page.get_by_label("Trail").uncheck()
    live.tab("World")
    n = len(live.scenario()["obstacles"])
    live.select("Tool", "Brush")
    live.page.mouse.click(*live.to_px(70.0, 30.0))
    live.poll(lambda: len(live.scenario()["obstacles"]) == n + 1, what="the painted dot")
    live.select("Tool", "Eraser")
    live.page.mouse.click(*live.to_px(70.0, 30.0))
    live.poll(lambda: "#" not in "".join(live.scenario()["obstacles"][-1]["rows"]),
              what="the dot erased")
    _dismiss(live)
    sc = live.scenario()
    st, g = sc["start"], sc["goal"]
    img = _poll_pixels(live, lambda i: _disc(live, i, st["x"], st["y"], START) > 20,
                       "the start")
    live.shot("erased-dot")
    assert "Render error" not in live.page.inner_text("body")
    assert _disc(live, img, g["x"], g["y"], GOAL) > 20
    live.tab("Run")
    live.select("Speed", "5x")
    live.page.get_by_role("button", name="Play").click()
    live.poll(lambda: live.state()["readouts"]["t"] > 8.0, timeout=60, what="8 s of run")
    live.page.get_by_role("button", name="Pause").click()
    live.poll(lambda: not live.state()["playing"], what="paused")
    s = live.state()
    assert math.dist((s["x"], s["y"]), (st["x"], st["y"])) > 5.0
    _poll_pixels(live, lambda i: _disc(live, i, s["x"], s["y"], RUNS[0], 1.5) > 15,
                 "the vehicle drawn where it is")
    live.shot("erased-dot-played")
    assert "Render error" not in live.page.inner_text("body")
    live.tab("World")
    live.page.get_by_role("button", name="New empty world").click()
    live.poll(lambda: live.scenario()["obstacles"] == [], what="the empty world")
    sc = live.scenario()
    st, g = sc["start"], sc["goal"]
    _poll_pixels(live, lambda i: _disc(live, i, st["x"], st["y"], START) > 20
                 and _disc(live, i, g["x"], g["y"], GOAL) > 20, "the empty world's markers")
    assert "Render error" not in live.page.inner_text("body")


def _cell_at(sc, x, y):
    """Whether the world's raster obstacles have a land cell at (x, y)."""
    for o in sc["obstacles"]:
        if o["kind"] == "raster":
            col = int((x - o["origin"][0]) // o["cell"])
            row = int((y - o["origin"][1]) // o["cell"])
            rows = o["rows"]
            if 0 <= row < len(rows) and 0 <= col < len(rows[row]) \
                    and rows[len(rows) - 1 - row][col] == "#":
                return True
    return False


def test_a_stroke_or_a_circle_drag_may_begin_over_an_obstacle(live):
    live.open()
    n = len(live.scenario()["obstacles"])
    live.select("Tool", "Circle")
    _drag(live, (36.0, 16.0), (42.0, 16.0), steps=10, pause=60)  # from obstacles[1]
    sc = live.poll(lambda: (s := live.scenario()) and len(s["obstacles"]) > n and s,
                   what="the circle")
    ob = sc["obstacles"][-1]
    assert ob["kind"] == "circle" and math.dist(ob["center"], (36.0, 16.0)) < 0.6
    assert abs(ob["radius"] - 6.0) < 0.6
    live.select("Tool", "Brush")
    _drag(live, (77.0, 54.5), (77.0, 72.0), steps=12, pause=60)  # from obstacles[3]
    sc = live.poll(lambda: (s := live.scenario()) and _cell_at(s, 77.0, 68.0) and s,
                   what="the stroke painted")
    assert _cell_at(sc, 77.0, 64.0) and not _cell_at(sc, 90.0, 68.0)
    live.page.wait_for_timeout(1000)
    live.shot("stroke-over-obstacle")


def test_jump_ahead_goes_on_from_a_step_that_already_breaks_the_barrier(live):
    live.open()
    live.tab("Run")
    live.page.get_by_label("Show candidate rollouts").check()
    jump = live.page.get_by_role("button", name="Jump ahead to a barrier break")
    found: list[int] = []
    for _ in range(3):
        n = len(found)
        jump.click()
        # done when the session lists one more break (the run's step count moves on
        # through the search's steps first: reading it would catch one on the way)
        steps = live.poll(lambda n=n: len(b := live.state()["barrier_steps"]) > n and b,
                          timeout=90, what="the run stepped on to a barrier break")
        assert len(steps) == n + 1 and steps[:n] == found, (steps, found)
        assert not found or steps[-1] > found[-1]  # on from the break it stood at
        found = steps
        live.poll(lambda k=found[-1]: live.state()["readouts"]["k"] == k,
                  what="the run standing at the break")
        seen = ", ".join(str(j) for j in found)
        live.poll(lambda seen=seen: f"Steps found breaking the barrier: {seen}." in
                  live.page.inner_text("body"), timeout=30, what=f"steps found {seen}")
        assert live.poll(lambda f=found: live.state()["barrier_steps"] == f, what="the list")
    _dismiss(live)
    live.shot("jump-ahead")


def _slider(live, label):
    """The value a slider shows (its thumb's aria-valuenow)."""
    return float(live.page.evaluate("""label => {
        const l = [...document.querySelectorAll('label')].find(e => e.textContent === label);
        return document.getElementById(l.htmlFor).querySelector('[role=slider]')
            .getAttribute('aria-valuenow'); }""", label))


def test_dragging_the_heading_knob_sets_the_panels_heading(live):
    live.open()
    st = live.scenario()["start"]
    L = 100.0 / 18.0  # the knob's distance from the start (layers/world.py knob_xy)
    knob = (st["x"] + L * math.cos(st["heading"]), st["y"] + L * math.sin(st["heading"]))
    _drag(live, knob, (st["x"] + L, st["y"] - L), steps=12, pause=60)  # to -45 degrees
    h = live.poll(lambda: abs((h := live.scenario()["start"]["heading"]) - st["heading"])
                  > 0.3 and h, what="the new heading")
    assert abs(math.degrees(h) + 45.0) < 3.0, math.degrees(h)
    live.poll(lambda: abs(_slider(live, "Start heading (deg)") - math.degrees(h)) < 0.6,
              what="the panel's heading at the knob's")


def test_the_api_docs_pages_ask_no_outside_host(live, server):
    """An offline classroom: /redoc and /docs load everything from this server (/redoc
    asked cdn.redoc.ly for Redocly's logo)."""
    from urllib.parse import urlsplit

    page, asked = live.page, []
    page.on("request", lambda r: asked.append(r.url))
    for path, title in (("/redoc", "AUV sandbox API"), ("/docs", "AUV sandbox API")):
        page.goto(server["base"] + path)
        live.poll(lambda title=title: title in page.inner_text("body"), timeout=30,
                  what=f"{path} rendered")
        page.wait_for_load_state("networkidle")
    outside = [u for u in asked if urlsplit(u).scheme in ("http", "https", "ws", "wss")
               and urlsplit(u).hostname not in ("127.0.0.1", "localhost")]
    assert not outside, outside
    assert any(u.endswith("/openapi.json") for u in asked)


def test_play_pause_and_step_stay_on_screen_when_the_panel_scrolls(live):
    live.open()
    page = live.page
    play = page.get_by_role("button", name="Play")
    before = play.bounding_box()
    crop = {k: int(before[k]) for k in ("x", "y", "width", "height")}

    def row(img):
        return img[crop["y"]:crop["y"] + crop["height"], crop["x"]:crop["x"] + crop["width"]]

    _dismiss(live)
    img0 = row(live.pixels())
    scrolled = play.evaluate("""b => { let p = b;
        while (p && getComputedStyle(p).overflowY !== 'scroll') p = p.parentElement;
        p.scrollTop = p.scrollHeight; return p.scrollTop; }""")
    assert scrolled > 200  # the World tab is longer than the window
    page.wait_for_timeout(500)
    live.shot("panel-scrolled")
    after = play.bounding_box()
    assert abs(after["y"] - before["y"]) < 1 and abs(after["x"] - before["x"]) < 1
    on_top = page.evaluate("""([x, y]) => document.elementFromPoint(x, y)
        .closest('button')?.textContent.trim()""", [after["x"] + after["width"] / 2,
                                                    after["y"] + after["height"] / 2])
    assert on_top == "Play"
    diff = np.abs(row(live.pixels()).astype(int) - img0.astype(int)).sum(axis=2)
    assert (diff > 60).mean() < 0.05  # the same button, drawn in the same place
    page.get_by_role("button", name="Step").click()  # and it still works from there
    live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="a step")
