"""The light follow view's feed (server/live/lite.py): one message a tick for every light
page, built from the hub's one frame; the world, the ground tiles and the runs in it as
the session has them; a slow page gets the newest state; the stream over real HTTP."""

from __future__ import annotations

import asyncio
import base64
import io
import json
import math
import time
import types

import httpx
import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.world.geometry import obstacle_geometry
from server.live import render
from server.live.follow import FollowHub
from server.live.layers import FieldKind, ViewState
from server.live.lite import MAX_SUBSCRIBERS, LiteFull, feed_for
from server.live.pacing import RenderBudget
from server.session.session import Session
from tests.helpers.wait import until


def _presenter(session, field=FieldKind.BARRIER, pos=(30.0, 29.9, 100.0),
               look=(30.0, 30.0, 0.0), fov=0.28):
    cam = types.SimpleNamespace(position=pos, look_at=look, fov=fov)
    return types.SimpleNamespace(session=session, owns_session=True,
                                 state=ViewState(field=field),
                                 client=types.SimpleNamespace(camera=cam))


def _hub(session, presenter):
    live = types.SimpleNamespace(views={0: presenter}, fps=12.5, follow_hubs={})
    live.follow_lock = __import__("threading").Lock()
    live.budget = RenderBudget(live)
    hub = FollowHub(live, "session/x", lambda: session, "tab x")
    hub._thread = types.SimpleNamespace(is_alive=lambda: True)  # ticked by the test
    live.follow_hubs["session/x"] = hub
    return hub


def _jpeg(src: str) -> np.ndarray:
    from PIL import Image

    raw = base64.b64decode(src.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(raw)).convert("RGB")).astype(int)


@pytest.fixture
def moving():
    s = Session(load_scenario("moving-obstacles"))
    yield s
    s.close()


def test_one_message_a_tick_for_every_light_page(moving):
    s = moving
    hub = _hub(s, _presenter(s))
    feed = feed_for(hub)
    loop = asyncio.new_event_loop()
    try:
        subs = [feed.subscribe(loop) for _ in range(3)]
        assert hub.followers == [feed]  # one member of the hub, whatever the pages
        for k in range(3):
            s.runs.step_once()
            hub._tick(list(hub.followers), float(k))
        assert feed.messages == 3 and hub.frames_taken == 3
        msgs = [json.loads(sub.take()) for sub in subs]
        assert all(sub.take() is None for sub in subs)  # the newest only: nothing queued
        assert msgs[0] == msgs[1] == msgs[2]
        m, fr = msgs[0], s.frame()
        # the runs as the session has them after 3 steps (not extrapolated: paused)
        r = m["d"]["runs"][0]
        assert (r["x"], r["y"]) == pytest.approx((fr.main.x, fr.main.y), abs=1e-3)
        assert len(r["pred"]) == len(fr.main.predicted)
        assert m["d"]["t"] == pytest.approx(fr.main.t, abs=1e-3)
        # the presenter's camera, top-down: its look-at point and the height it shows
        cx, cy, span = m["d"]["camera"]
        assert (cx, cy) == (30.0, 30.0)
        assert span == pytest.approx(2 * math.hypot(0.1, 100) * math.tan(0.14), rel=1e-3)
        assert m["d"]["own_camera"][2] == pytest.approx(max(100, 100 / 1.25) * 1.06)
        # the world: every obstacle's outline, a moving one with its velocity
        sc = s.world.scenario
        w = m["world"]
        assert len(w["obstacles"]) == len(sc.obstacles)
        for o in w["obstacles"]:
            src = sc.obstacles[o["i"]]
            geom = obstacle_geometry(src)
            ring = np.asarray(o["rings"][0])
            assert abs(_area(ring) - geom.area) / geom.area < 0.03
            if getattr(src, "moving", False):
                assert o["v"] == pytest.approx(list(src.velocity))
            else:
                assert o["v"] is None
        # the ground tile: the barrier's colours where the session's field has them
        (tile,) = m["tiles"]
        img = _jpeg(tile["src"])
        assert tile["box"] == [0.0, 0.0, 100.0, 100.0]
        assert img.shape[:2] == sc.map.shape
        h = s.frame(field=True).field.barrier
        far = np.argwhere(np.isfinite(h) & (h >= 1.0) & ~fr.occ)[0]
        assert np.abs(img[tuple(far)] - render.viridis()[255]).max() < 24  # h = 1: yellow
        occ = np.argwhere(fr.occ)[len(np.argwhere(fr.occ)) // 2]
        assert np.abs(img[tuple(occ)] - render.OBSTACLE).max() < 40
        assert m["d"]["tiles"] == [tile["id"]]
        assert m["panel"]["legend"]["kind"] == "barrier h"
        assert m["panel"]["readouts"][0] == ["time", f"{fr.main.t:.1f} s"]
        # nothing moved: no message (a paused run costs the pages nothing)
        hub._tick(list(hub.followers), 3.0)
        assert feed.messages == 3 and all(sub.take() is None for sub in subs)
        # a page opened later gets the world and the ground it missed, with the next tick
        late = feed.subscribe(loop)
        s.runs.step_once()
        hub._tick(list(hub.followers), 4.0)
        m2 = json.loads(late.take())
        assert m2["world"] == w and [t["id"] for t in m2["tiles"]] == [tile["id"]]
        m1 = json.loads(subs[0].take())
        assert "world" not in m1  # the others had it: the world did not change
        assert m1["d"]["runs"][0]["x"] != r["x"]
        for sub in subs + [late]:
            feed.unsubscribe(sub)
        assert hub.followers == []  # no page: the hub's loop may end
    finally:
        loop.close()


def _area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_the_field_layer_the_presenter_chose(moving):
    """The presenter shows no field: the tile is plain water and obstacle cells."""
    s = moving
    hub = _hub(s, _presenter(s, field=FieldKind.NONE))
    feed = feed_for(hub)
    loop = asyncio.new_event_loop()
    try:
        sub = feed.subscribe(loop)
        hub._tick(list(hub.followers), 0.0)
        m = json.loads(sub.take())
        img = _jpeg(m["tiles"][0]["src"])
        fr = s.frame()
        water = np.argwhere(~fr.occ)[0]
        assert np.abs(img[tuple(water)] - render.WATER).max() < 12
        assert m["panel"]["legend"]["range"] is None
    finally:
        loop.close()


def test_light_pages_are_bounded(moving, monkeypatch):
    import server.live.lite as lite

    monkeypatch.setattr(lite, "MAX_SUBSCRIBERS", 2)
    hub = _hub(moving, _presenter(moving))
    feed = feed_for(hub)
    loop = asyncio.new_event_loop()
    try:
        feed.subscribe(loop)
        feed.subscribe(loop)
        with pytest.raises(LiteFull, match="2 light views"):
            feed.subscribe(loop)
    finally:
        loop.close()
    assert MAX_SUBSCRIBERS >= 40  # a class of 40 on the light view


def test_the_stream_over_http(tmp_path):
    """A real `serve`: the stream of a live tab (text/event-stream, JSON messages with the
    world and ground first, the vehicle moving while the tab plays), a problem for an
    unknown tab, the page counted in /live/stats while open, and the server stopping
    promptly with a stream open."""
    from tests.helpers.live_ws import Tab
    from tests.helpers.serve import Serve

    srv = Serve(["--scenario", "moving-obstacles"],
                env={"AUV_DATA_DIR": str(tmp_path), "AUV_WORKERS": "1"})
    tab = None
    try:
        api = httpx.Client(base_url=srv.base, timeout=30.0)
        r = api.get("/live/follow/nosuch/events")
        assert r.status_code == 404
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "no open tab 'nosuch'" in r.json()["detail"]
        assert api.get("/live/follow/class/NOPE1/events").status_code == 404
        tab = Tab(srv.viser_port, srv.base)
        sid = until(lambda: [x["id"] for x in api.get("/live/sessions").json()],
                    "the tab's session", 60)[0]
        play = until(lambda: tab.uuid("GuiButtonGroupMessage",
                                      lambda pr: "Play" in pr.get("options", ())),
                     "the Play button", 60)
        xs, first = [], None
        with api.stream("GET", f"/live/follow/{sid}/events") as st:
            assert st.status_code == 200
            assert st.headers["content-type"].startswith("text/event-stream")
            assert api.get("/live/stats").json()["light_views"] == 1
            t0 = time.time()
            for line in st.iter_lines():
                if not line.startswith("data: "):
                    continue
                m = json.loads(line[6:])
                if "d" not in m:
                    continue  # the panel's texts alone
                if first is None:
                    first = m
                    tab.send({"type": "GuiUpdateMessage", "uuid": play,
                              "updates": {"value": "Play"}})
                xs.append(m["d"]["runs"][0]["x"])
                if xs[-1] > xs[0] + 1.0 or time.time() - t0 > 60:
                    break
        assert "world" in first and first["tiles"], "the world and ground come first"
        assert xs[-1] > xs[0] + 1.0, "the vehicle never moved in the stream"
        until(lambda: api.get("/live/stats").json()["light_views"] == 0,
              "the closed stream to be let go", 10)
        # a page that asks for fewer messages gets at most one every every_ms, the newest
        arrived = []
        with api.stream("GET", f"/live/follow/{sid}/events?every_ms=500") as st:
            for line in st.iter_lines():
                if line.startswith("data: "):
                    arrived.append((time.monotonic(), json.loads(line[6:])))
                if len(arrived) == 6:
                    break
        gaps = np.diff([t for t, _ in arrived])
        assert gaps.min() > 0.45, gaps  # the run plays: at 12.5 a second without it
        xs = [m["d"]["runs"][0]["x"] for _, m in arrived if "d" in m]
        assert xs == sorted(xs) and xs[-1] > xs[0]
        for bad in ("-1", "5001", "often"):
            r = api.get(f"/live/follow/{sid}/events", params={"every_ms": bad})
            assert r.status_code == 422
            assert r.json()["errors"][0]["field"] == "every_ms"
        with api.stream("GET", f"/live/follow/{sid}/events") as st:
            next(st.iter_lines())  # open while the server stops
            t0 = time.time()
            srv.proc.terminate()
            srv.proc.wait(timeout=20)
            assert time.time() - t0 < 15
    finally:
        if tab is not None:
            tab.close()
        srv.stop()
