"""The live sandbox in a real headless Chromium: the map, editing, running, saving."""

from __future__ import annotations

import math

import numpy as np

from planner.contract.scenario import loads_scenario


def test_landing_page_embeds_the_live_view_and_the_map_renders(live, server):
    page = live.page
    page.goto(server["base"] + "/")
    assert "REST API docs" in page.inner_text("body")
    frame = page.frame_locator("iframe#live")
    frame.locator("canvas").first.wait_for(timeout=30_000)
    live.page = page
    # pixels, not a sleep: the map area of the iframe turns coloured, the goal is red
    box = page.locator("iframe#live").bounding_box()
    rendered = None
    for _ in range(150):
        img = live.pixels()
        sub = img[int(box["y"]):int(box["y"] + box["height"]),
                  int(box["x"]):int(box["x"] + box["width"] * 0.7)].astype(int)
        coloured = (np.abs(sub - 255).sum(axis=2) > 60).mean()
        red = ((sub[..., 0] > 180) & (sub[..., 1] < 90) & (sub[..., 2] < 90)).sum()
        if coloured > 0.3 and red > 30:
            rendered = img
            break
        page.wait_for_timeout(200)
    assert rendered is not None, "the map never rendered inside the landing page"
    live.shot("landing")


def test_clicking_vertices_draws_a_polygon_obstacle(live):
    live.open()
    n0 = len(live.scenario()["obstacles"])
    live.select("Tool", "Polygon")
    verts = [(55.0, 25.0), (68.0, 25.0), (68.0, 38.0), (62.0, 30.0), (55.0, 38.0)]  # concave
    for x, y in verts:
        live.page.mouse.click(*live.to_px(x, y))
        live.page.wait_for_timeout(150)
    live.page.mouse.click(*live.to_px(*verts[0]))  # click the first vertex: close
    sc = live.poll(lambda: (s := live.scenario()) and len(s["obstacles"]) > n0 and s,
                   what="the polygon in the session's scenario")
    poly = sc["obstacles"][-1]
    assert poly["kind"] == "polygon" and len(poly["points"]) == len(verts)
    for (x, y), (px, py) in zip(verts, poly["points"], strict=True):
        assert math.hypot(x - px, y - py) < 1.5
    live.page.wait_for_timeout(500)
    live.shot("polygon-drawn")


def test_dragging_the_goal_moves_it(live):
    live.open()
    g = live.scenario()["goal"]
    target = (80.0, 70.0)
    x0, y0 = live.to_px(g["x"], g["y"])
    x1, y1 = live.to_px(*target)
    m = live.page.mouse
    m.move(x0, y0)
    m.down()
    for k in range(1, 16):
        m.move(x0 + (x1 - x0) * k / 15, y0 + (y1 - y0) * k / 15)
        live.page.wait_for_timeout(40)
    m.up()
    goal = live.poll(lambda: (gg := live.scenario()["goal"]) and
                     math.hypot(gg["x"] - target[0], gg["y"] - target[1]) < 2.0 and gg,
                     what="the goal at its new place")
    assert goal["tolerance"] == g["tolerance"]
    live.shot("goal-dragged")


def test_play_moves_the_vehicle_and_the_trail_grows(live):
    live.open()
    s0 = live.state()
    live.tab("Run")
    live.page.get_by_role("button", name="Play").click()
    s1 = live.poll(lambda: (s := live.state()) and s["trail_len"] > s0["trail_len"] + 20 and s,
                   what="the vehicle to move")
    assert math.hypot(s1["x"] - s0["x"], s1["y"] - s0["y"]) > 0.5
    img_a = live.pixels()
    live.page.wait_for_timeout(1500)
    img_b = live.pixels()
    assert (np.abs(img_a.astype(int) - img_b.astype(int)).sum(axis=2) > 30).sum() > 20, \
        "nothing moved on screen"
    live.shot("running")
    live.page.get_by_role("button", name="Pause").click()


def test_a_parameter_change_reaches_the_planner(live):
    live.open()
    live.tab("Run")
    box = live.page.get_by_label("gamma", exact=True)
    box.fill("0.15")
    box.press("Enter")
    live.poll(lambda: abs(live.state()["planner_params"].get("gamma", 0) - 0.15) < 1e-9,
              what="gamma = 0.15 in the planner")
    live.page.get_by_role("button", name="Step").click()
    live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="one step")
    assert abs(live.state()["planner_params"]["gamma"] - 0.15) < 1e-9


def test_save_downloads_a_scenario_that_validates(live, tmp_path):
    live.open()
    with live.page.expect_download(timeout=20_000) as dl:
        live.page.get_by_role("button", name="Save / download").click()
    path = tmp_path / "saved.json"
    dl.value.save_as(path)
    sc = loads_scenario(path.read_text())
    assert sc.name == "moving-obstacles"
    assert sc.model_dump(mode="json") == loads_scenario(
        live.api.get(f"/live/sessions/{live.id}/scenario").text).model_dump(mode="json")


def test_two_pages_have_independent_sessions(live, browser, server):
    from tests.server.live.browser.conftest import VIEWPORT, Live

    live.open()
    ctx = browser.new_context(viewport=VIEWPORT)
    other = Live(ctx.new_page(), server).open()
    try:
        assert other.id != live.id
        n = len(other.scenario()["obstacles"])
        live.select("Tool", "Circle")
        live.page.mouse.click(*live.to_px(60.0, 30.0))
        live.page.wait_for_timeout(200)
        live.page.mouse.click(*live.to_px(63.0, 30.0))
        live.poll(lambda: len(live.scenario()["obstacles"]) == n + 1, what="the circle")
        live.tab("Run")
        live.page.get_by_role("button", name="Step").click()
        live.poll(lambda: live.state()["readouts"]["k"] >= 1, what="a step in page A")
        assert len(other.scenario()["obstacles"]) == n
        assert other.state()["readouts"]["k"] == 0
        other.shot("second-page")
    finally:
        ctx.close()


def test_a_map_of_several_hundred_metres_is_drawn(live, tmp_path):
    """A 600 m map puts the top-down camera about 2,300 m up, past the viewer's default
    far plane (1,000 m): the camera's far plane follows, and the map is drawn."""
    import json

    live.open()
    sc = live.scenario()
    sc.update(name="wide-water", obstacles=[
        {"kind": "circle", "center": [300.0, 300.0], "radius": 40.0}])
    sc["map"] = {"width": 600.0, "height": 600.0, "resolution": 3.0}
    sc["start"] = {"x": 30.0, "y": 30.0, "heading": 0.8}
    sc["goal"] = {"x": 560.0, "y": 560.0, "tolerance": 5.0}
    path = tmp_path / "wide.json"
    path.write_text(json.dumps(sc))
    live.page.locator("input[type=file]").first.set_input_files(str(path))
    live.poll(lambda: live.scenario()["name"] == "wide-water", what="the uploaded world")
    live.wait_rendered()
    x, y = live.to_px(300.0, 300.0)  # the island's centre: drawn dark on the water
    wx, wy = live.to_px(150.0, 450.0)

    def contrast() -> float:  # polled: the first images after the upload may be the old map
        img = live.pixels()
        island = img[int(y) - 3:int(y) + 4, int(x) - 3:int(x) + 4].astype(int)
        water = img[int(wy) - 3:int(wy) + 4, int(wx) - 3:int(wx) + 4].astype(int)
        d = float(np.abs(island.mean(axis=(0, 1)) - water.mean(axis=(0, 1))).sum())
        return d if d > 60 else 0.0

    live.poll(contrast, timeout=40, what="the island drawn dark on the water")
