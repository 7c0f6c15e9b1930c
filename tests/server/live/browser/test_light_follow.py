"""The light follow view in a real browser (static/follow.html on its 2D canvas): what a
follow link opens on a browser without a GPU, the presenter's camera or the whole map,
the followed run moving on it; pixels, not words."""

from __future__ import annotations

import math
import re
from urllib.parse import quote

import numpy as np

from tests.server.live.browser.conftest import VIEWPORT, Live

RED = ((180, 256), (0, 90), (0, 90))  # the goal disc and run 1 (its vehicle, its trail)


def _role_url(server, path: str) -> str:
    port = re.search(r":(\d+)/", server["viser"]).group(1)
    return server["viser"] + "?websocket=" + quote(f"ws://127.0.0.1:{port}{path}", safe="")


class Light:
    """The light page, with the world -> pixel mapping of its whole-map camera (the map's
    middle, max(H, W / 1.25) * 1.06 m of it top to bottom, as the full view's)."""

    def __init__(self, page, world: dict):
        self.page, self.w, self.h = page, world["map"]["width"], world["map"]["height"]

    def pixels(self) -> np.ndarray:
        from io import BytesIO

        from PIL import Image

        return np.asarray(Image.open(BytesIO(self.page.screenshot())).convert("RGB"))

    def to_px(self, x: float, y: float) -> tuple[int, int]:
        b = self.page.locator("#map").bounding_box()
        k = b["height"] / (max(self.h, self.w / 1.25) * 1.06)
        return (int(b["x"] + b["width"] / 2 + (x - self.w / 2) * k),
                int(b["y"] + b["height"] / 2 - (y - self.h / 2) * k))

    def count(self, img: np.ndarray, x: float, y: float, colour, r: int = 7) -> int:
        px, py = self.to_px(x, y)
        sub = img[max(py - r, 0):py + r + 1, max(px - r, 0):px + r + 1].astype(int)
        ok = np.ones(sub.shape[:2], bool)
        for c, (lo, hi) in enumerate(colour):
            ok &= (sub[..., c] >= lo) & (sub[..., c] < hi)
        return int(ok.sum())


def test_a_follow_link_without_a_gpu_opens_the_light_view(browser, server):
    ctx_t = browser.new_context(viewport=VIEWPORT)
    ctx_f = browser.new_context(viewport=VIEWPORT)
    try:
        # the presenter zooms in on the vehicle (presenter mode, 4x)
        t = Live(ctx_t.new_page(), server)
        t.open(_role_url(server, "/?presenter=1&zoom=4"))
        sc = t.scenario()
        page = ctx_f.new_page()
        # the landing page gives this browser (software WebGL) the light view ...
        page.goto(f"{server['base']}/?follow={t.id}")
        src = page.get_attribute("#live", "src")
        assert src == f"/static/follow.html?follow={t.id}"
        page.goto(f"{server['base']}/?follow={t.id}&view=full")
        assert page.get_attribute("#live", "src").startswith(server["viser"][:-1])
        # ... which draws the presenter's camera: zoomed on the start, the goal out of view
        page.goto(f"{server['base']}{src}")
        f = Light(page, sc)
        switch = page.get_by_role("checkbox", name="Follow the presenter's camera")
        assert switch.is_checked()
        gx, gy = sc["goal"]["x"], sc["goal"]["y"]
        t.poll(lambda: "session" in page.inner_text("#status"), timeout=40,
               what="the light page's first message")

        def zoomed():
            img = f.pixels()
            b = page.locator("#map").bounding_box()
            sub = img[int(b["y"]):int(b["y"] + b["height"]),
                      int(b["x"]):int(b["x"] + b["width"])]
            # one obstacle fills more of the view than the whole map's does: few
            # border-dark pixels of the map's edge, the goal disc nowhere near its place
            return f.count(img, gx, gy, RED, r=12) == 0 and sub.std() > 10
        t.poll(zoomed, timeout=40, what="the presenter's zoomed camera")
        zoomed_img = f.pixels()
        # the switch off: the whole map, the goal disc where the map puts it
        switch.click()
        assert page.inner_text("#camera") == "Camera: the whole map (your own)."
        t.poll(lambda: f.count(f.pixels(), gx, gy, RED) > 40, timeout=10,
               what="the goal disc on the whole map")
        assert np.abs(f.pixels().astype(int) - zoomed_img).mean() > 10
        # the presenter plays: its vehicle moves on the light page
        st0 = t.state()
        t.page.get_by_role("button", name="Play").click()
        t.poll(lambda: math.dist((t.state()["x"], t.state()["y"]),
                                 (st0["x"], st0["y"])) > 12.0, timeout=60,
               what="the presenter's run to go 12 m")
        t.page.get_by_role("button", name="Pause").click()
        st = t.poll(lambda: s if not (s := t.state())["playing"] else None,
                    what="the pause")

        def vehicle_drawn():
            img = f.pixels()
            return f.count(img, st["x"], st["y"], RED) > 20
        t.poll(vehicle_drawn, timeout=20, what="the vehicle where the session has it")
        page.screenshot(path=str(_shots() / "light-follower.png"))
    finally:
        ctx_f.close()
        ctx_t.close()


def _shots():
    from tests.server.live.browser.conftest import SHOTS

    return SHOTS


def test_a_class_follow_link_on_the_light_view_shows_the_presenter(browser, server):
    """`/?class=CODE&follow` on this browser: the light view of whoever presents the
    class, its map the teacher's world (the goal disc where the map puts it)."""
    ctx_t = browser.new_context(viewport=VIEWPORT)
    ctx_f = browser.new_context(viewport=VIEWPORT)
    try:
        t = Live(ctx_t.new_page(), server)
        t.open()
        t.tab("Share")
        t.page.get_by_role("button", name="Start a class").click()
        code = t.poll(lambda: re.search(r"Class ([A-Z0-9]{5}) \(you present it\)",
                                        t.page.inner_text("body")),
                      what="the class code").group(1)
        page = ctx_f.new_page()
        page.goto(f"{server['base']}/?class={code}&follow")
        src = page.get_attribute("#live", "src")
        assert src == f"/static/follow.html?class={code}&follow="
        page.goto(f"{server['base']}{src}")
        t.poll(lambda: f"Following class {code}" in page.inner_text("#title"), timeout=40,
               what="the class's light view")
        sc = t.scenario()
        f = Light(page, sc)
        page.get_by_role("checkbox", name="Follow the presenter's camera").click()
        t.poll(lambda: f.count(f.pixels(), sc["goal"]["x"], sc["goal"]["y"], RED) > 40,
               timeout=20, what="the goal disc of the teacher's world")
    finally:
        ctx_f.close()
        ctx_t.close()
