"""A class in real tabs: a teacher, a follower and students, each in its own browser
context; pixels of their maps and of the board, never the mere presence of a word."""

from __future__ import annotations

import re
import time
from urllib.parse import quote

import httpx
import numpy as np
import pytest

from tests.server.live.browser.conftest import SHOTS, VIEWPORT, Live


def _tab(browser, server):
    ctx = browser.new_context(viewport=VIEWPORT)
    return ctx, Live(ctx.new_page(), server)


def _role_url(server, path: str) -> str:
    """viser's page on the live port with its websocket at `path` (the landing page's
    links do the same: static/index.html)."""
    port = re.search(r":(\d+)/", server["viser"]).group(1)
    return server["viser"] + "?websocket=" + quote(f"ws://127.0.0.1:{port}{path}", safe="")


def _open(live, url: str, timeout: float = 90.0):
    """Open a role's page and wait for its session and its map (slower than an own tab
    on a loaded machine: the fork's world is built before the page gets its scene)."""
    live.page.goto(url)
    m = live.poll(lambda: re.search(r"session ([0-9a-f]{8})", live.page.inner_text("body")),
                  timeout=timeout, what="the tab's session")
    live.id = m.group(1)
    live.wait_rendered(timeout=timeout)
    return live


def _map(live) -> np.ndarray:
    """The middle of the map (away from the corner notices), as RGB ints."""
    img = live.pixels().astype(int)
    b = live.canvas_box()
    x0, x1 = int(b["x"] + 0.25 * b["width"]), int(b["x"] + 0.75 * b["width"])
    y0, y1 = int(b["y"] + 0.25 * b["height"]), int(b["y"] + 0.9 * b["height"])
    return img[y0:y1, x0:x1]


def _same_map(a: Live, b: Live, timeout: float = 40.0) -> float:
    """Poll until the two tabs' maps agree (mean absolute difference per channel)."""
    deadline, diff = time.time() + timeout, None
    while time.time() < deadline:
        diff = float(np.abs(_map(a) - _map(b)).mean())
        if diff < 6.0:
            return diff
        time.sleep(0.3)
    raise AssertionError(f"the maps never agreed (mean difference {diff:.1f})")


def _load_bundled(live, name: str) -> None:
    live.tab("World")
    live.select("Bundled scenario", name)
    live.page.get_by_role("button", name="Load bundled").click()
    live.poll(lambda: live.scenario()["name"] == name, what=f"{name} loaded")


@pytest.fixture
def teacher(browser, server):
    ctx, t = _tab(browser, server)
    t.open()
    t.tab("Share")
    t.page.get_by_role("button", name="Start a class").click()
    m = t.poll(lambda: re.search(r"Class ([A-Z0-9]{5}) \(you present it\)",
                                 t.page.inner_text("body")), what="the class code")
    t.code = m.group(1)
    yield t
    ctx.close()


def test_followers_see_the_presenters_world_run_and_camera_read_only(browser, server,
                                                                     teacher):
    code = teacher.code
    ctx, f = _tab(browser, server)
    try:
        f.page.goto(_role_url(server, f"/follow/class/{code}"))
        f.poll(lambda: f"Following class {code}" in f.page.inner_text("body"),
               timeout=40, what="the follower's panel")
        assert f.page.get_by_role("button", name="Play").count() == 0  # nothing to drive
        assert f.page.get_by_role("checkbox", name="Follow the presenter's camera"
                                  ).is_checked()
        _same_map(teacher, f)
        before = _map(f)
        _load_bundled(teacher, "convergence")  # the teacher changes world: so does f
        f.poll(lambda: float(np.abs(_map(f) - before).mean()) > 10.0, timeout=40,
               what="the follower's map to change")
        _same_map(teacher, f)
        teacher.page.get_by_role("button", name="Play").click()
        teacher.poll(lambda: teacher.state()["readouts"]["t"] > 3.0, timeout=60,
                     what="the run to go")
        # one simulation: the follower's session list is the teacher's alone
        ids = [s["id"] for s in teacher.api.get("/live/sessions").json()]
        assert teacher.id in ids
        teacher.page.get_by_role("button", name="Pause").click()
        _same_map(teacher, f)  # the vehicle, the trail and the sonar where the teacher's are
        f.shot("class-follower")
    finally:
        ctx.close()


def test_students_get_the_teachers_world_and_their_runs_reach_the_board(browser, server,
                                                                        teacher):
    code = teacher.code
    ctx, s = _tab(browser, server)
    bctx = browser.new_context(viewport={"width": 1400, "height": 900})
    try:
        _open(s, _role_url(server, f"/class/{code}?name=Ann"))
        api = httpx.Client(base_url=server["base"], timeout=10.0)
        assert api.get(f"/api/classes/{code}/runs").json()["students"] == ["Ann"]
        _load_bundled(teacher, "convergence")
        teacher.tab("Share")
        teacher.page.get_by_role("button", name="Send this world to the class").click()
        s.poll(lambda: s.scenario()["name"] == "convergence", what="the world sent")
        _same_map(teacher, s)  # the student's map is the teacher's world
        _load_bundled(teacher, "moving-obstacles")  # and again, a world with obstacles
        teacher.tab("Share")
        teacher.page.get_by_role("button", name="Send this world to the class").click()
        s.poll(lambda: s.scenario()["name"] == "moving-obstacles", what="the second world")
        s.tab("Run")
        s.select("Speed", "max")
        s.page.get_by_role("button", name="Play").click()
        rows = s.poll(lambda: api.get(f"/api/classes/{code}/runs").json()["runs"],
                      timeout=120, what="the run on the board")
        assert rows[0]["student"] == "Ann" and rows[0]["status"] == "reached"
        csv = api.get(f"/api/classes/{code}/runs?format=csv").text.splitlines()
        assert csv[0].startswith("seq,student,planner") and ",Ann,mpc-fmcbf," in csv[1]
        board = bctx.new_page()
        board.goto(f"{server['base']}/class/{code}")
        from io import BytesIO

        from PIL import Image

        def green_dots() -> int:
            box = board.locator("#scatter").bounding_box()
            img = np.asarray(Image.open(BytesIO(board.screenshot())).convert("RGB"))
            plot = img[int(box["y"]):int(box["y"] + box["height"]),
                       int(box["x"]):int(box["x"] + box["width"])].astype(int)
            return int(((np.abs(plot - np.array([0x1e, 0x9e, 0x3c])).sum(axis=2)) < 40).sum())

        # the reached run's dot (r = 7 px) on the scatter, drawn from the board's poll
        assert s.poll(lambda: green_dots() > 60, timeout=60, what="the run's dot")
        assert "Ann" in board.locator("#rows").inner_text()
        board.screenshot(path=str(SHOTS / "class-board.png"))
    finally:
        bctx.close()
        ctx.close()


def test_a_share_link_gives_the_recipient_their_own_copy(browser, server):
    ctx, a = _tab(browser, server)
    ctx2, b = _tab(browser, server)
    try:
        a.open()
        _load_bundled(a, "convergence")
        a.tab("Share")
        a.page.get_by_role("button", name="Share link (a copy of this world)").click()
        m = a.poll(lambda: re.search(r"\?share=([A-Za-z0-9_-]+)", a.page.inner_text("body")),
                   what="the share link")
        _open(b, _role_url(server, f"/fork/{m.group(1)}"))
        assert b.id != a.id and b.scenario() == a.scenario()
        _same_map(a, b)
        _load_bundled(b, "narrow-waterway")  # the copy is b's own
        assert a.scenario()["name"] == "convergence"
    finally:
        ctx.close()
        ctx2.close()


def test_a_link_that_cannot_be_honoured_says_so_on_the_page(browser, server):
    ctx, t = _tab(browser, server)
    try:
        t.page.goto(_role_url(server, "/fork/no-such-link"))
        t.poll(lambda: "This world could not be opened" in t.page.inner_text("body"),
               timeout=40, what="the refusal on the page")
        assert "unknown or has expired" in t.page.inner_text("body")
    finally:
        ctx.close()


def test_a_reloaded_tab_keeps_its_session(browser, server):
    """The landing page gives each browser tab an id: a reload (or a dropped connection)
    brings back the same session, world and all."""
    ctx, t = _tab(browser, server)
    try:
        page = t.page
        page.goto(server["base"] + "/")
        frame = page.frame_locator("iframe#live")

        def session_id():
            m = re.search(r"session ([0-9a-f]{8})", frame.locator("body").inner_text())
            return m and m.group(1)
        sid = t.poll(session_id, timeout=60, what="the session")
        t.id = sid
        frame.get_by_role("combobox", name="Bundled scenario").click()
        frame.get_by_role("option", name="convergence", exact=True).click()
        frame.get_by_role("button", name="Load bundled").click()
        t.poll(lambda: t.scenario()["name"] == "convergence", what="the world loaded")
        page.reload()
        assert t.poll(session_id, timeout=60, what="the session after the reload") == sid
        assert t.scenario()["name"] == "convergence"
    finally:
        ctx.close()
