"""The light follow view: a follow link drawn as a plain SVG page instead of WebGL.

A browser without a GPU (SwiftShader, llvmpipe: a thin client, a virtual machine) redraws
viser's WebGL map in tens of milliseconds of CPU; thirty such tabs on one machine show a
frame a second. The light view (static/follow.html) draws the same world, runs and
playback as SVG, only when new data comes, from one stream of JSON events
(`GET /live/follow/{session}/events`, server-sent events).

One `LiteFeed` per followed target is a member of that target's `FollowHub` (follow.py),
beside the viser followers: the hub takes ONE frame a tick for all of them, and the feed
turns it into ONE message for every light page (the ground image through the same
`FieldLayer`, its tiles JPEG-encoded once). The page owns its camera: "Follow the
presenter's camera" is answered on the page, from the presenter's camera that comes with
every message, without a round trip.
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import re
import threading
from typing import Any

import numpy as np
import shapely

from planner.world.geometry import obstacle_geometry
from server.live import render
from server.live.follow import FOV, mirror_state
from server.live.layers import ViewState, drawn_pose, drawn_time, pixel_m, whole_span
from server.live.layers.field import FieldLayer
from server.live.layers.palette import palette
from server.live.layers.world import map_size
from server.live.text import readout_rows, status_text
from server.session.frame import Frame

MAX_SUBSCRIBERS = 200  # light pages on one server at once
STREAM_S = 3600.0  # a stream ends after this (the page's EventSource reconnects at once)
KEEPALIVE_S = 15.0  # a comment line this often on a quiet stream
JPEG_QUALITY = 90  # as the viser tiles'
FIELD_S = 1.0  # a changing ground image is sent at most this often (s)
PANEL_S = 0.5  # the panel's texts at most this often (s)


class LiteFull(Exception):
    """MAX_SUBSCRIBERS light pages are open."""


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def _xy(a: np.ndarray, nd: int = 2) -> list:
    return np.round(np.asarray(a, float), nd).tolist()


class _Tile:
    """A ground tile as FieldLayer places it (the viser image node's stand-in)."""

    def __init__(self, sink: _Sink, name: str, w: float, h: float, pos: tuple):
        self.sink, self.name, self.visible = sink, name, False
        self.box = [pos[0] - w / 2, pos[1] - h / 2, w, h]  # x0, y0, w, h (m)
        self._image: np.ndarray | None = None

    @property
    def image(self) -> np.ndarray | None:
        return self._image

    @image.setter
    def image(self, rgb: np.ndarray) -> None:
        self._image = rgb
        self.sink.dirty.add(self.name)

    def remove(self) -> None:
        self.sink.tiles.pop(self.name, None)

    def on_drag(self, _button: str):
        return lambda fn: fn  # nothing on the light page drags


class _Sink:
    """The scene FieldLayer draws on: its tiles, and which changed since last taken."""

    def __init__(self) -> None:
        self.tiles: dict[str, _Tile] = {}
        self.dirty: set[str] = set()

    def add_image(self, name: str, image: np.ndarray, render_width: float,
                  render_height: float, position: tuple, **_kw: Any) -> _Tile:
        self.tiles[name] = _Tile(self, name, render_width, render_height, position)
        return self.tiles[name]

    def take(self) -> dict[str, str]:
        """The changed tiles' JSON (box and JPEG), each encoded once."""
        import imageio.v3 as iio

        out = {}
        for name in sorted(self.dirty):
            t = self.tiles.get(name)
            if t is None or t.image is None:
                continue
            jpeg = iio.imwrite("<bytes>", t.image, extension=".jpeg", quality=JPEG_QUALITY)
            out[name] = json.dumps({"id": name, "box": _xy(t.box, 3),
                                    "src": "data:image/jpeg;base64," +
                                    base64.b64encode(jpeg).decode()})
        self.dirty.clear()
        return out


class Subscriber:
    """One light page's stream: the newest of each part of a message, waiting to be sent
    (a slow page gets the latest state, never a backlog; ground tiles accumulate)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, every: float = 0.0):
        self.loop, self.event = loop, asyncio.Event()
        self.every = every  # s between two messages at least (the page asks: ?every_ms=)
        self._lock = threading.Lock()
        self.parts: dict[str, str] = {}  # "d", "panel", "world": JSON, the newest
        self.tiles: dict[str, str] = {}
        self.sent = 0

    def offer(self, parts: dict[str, str], tiles: dict[str, str]) -> None:
        with self._lock:
            self.parts.update(parts)
            self.tiles.update(tiles)
        try:
            self.loop.call_soon_threadsafe(self.event.set)
        except RuntimeError:  # the server's loop has closed: the stream is ending
            pass

    def take(self) -> str | None:
        """The message to send now (JSON), or None."""
        with self._lock:
            if not self.parts and not self.tiles:
                return None
            out = [f'"{k}":{v}' for k, v in sorted(self.parts.items())]
            if self.tiles:
                out.append('"tiles":[' + ",".join(self.tiles.values()) + "]")
            self.parts, self.tiles = {}, {}
        self.sent += 1
        return "{" + ",".join(out) + "}"


class LiteFeed:
    """The light pages of one follow hub: a member of the hub while any is open."""

    owns_session = False

    def __init__(self, hub: Any):
        self.hub = hub
        self._lock = threading.Lock()
        self.subs: list[Subscriber] = []
        self.messages = 0  # messages built (at most one a tick, for every page)
        self._reset()

    def _reset(self, is_3d: bool = False) -> None:
        self.is_3d = is_3d
        self.state = ViewState()
        self.sink = _Sink()
        self.field = FieldLayer(self.sink, self.state, None, self._legend,
                                memo=self.hub.images,
                                period=self._field_period)
        self.legend: dict[str, Any] | None = None
        self.world_key: tuple | None = None
        self.last: dict[str, str] = {}  # the newest of each part (a new page's first)
        self.tiles_json: dict[str, str] = {}
        self._panel_t = -math.inf

    def _field_period(self, floor: float) -> float:
        return max(FIELD_S, self.hub.live.budget.field_period(floor))

    @property
    def closed(self) -> bool:
        return not self.subs

    def subscribe(self, loop: asyncio.AbstractEventLoop, every: float = 0.0) -> Subscriber:
        with self._lock:
            if sum(len(f.subs) for f in lite_feeds(self.hub.live)) >= MAX_SUBSCRIBERS:
                raise LiteFull(f"{MAX_SUBSCRIBERS} light views are open on this server")
            sub = Subscriber(loop, every)
            if self.last:  # what came before: the world, the ground, the newest state
                sub.offer(dict(self.last), dict(self.tiles_json))
            self.subs.append(sub)
            first = len(self.subs) == 1
        if first:
            self.hub.add(self)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        with self._lock:
            if sub in self.subs:
                self.subs.remove(sub)
            empty = not self.subs
        if empty:
            self.hub.remove(self)

    # the hub's follower interface (follow.FollowHub._tick)
    def wants(self, prev: Frame | None) -> tuple[bool, bool, bool]:
        if self.is_3d:
            return False, False, False
        return self.field.wants_field(prev), self.field.wants_arrival(), False

    def mirror(self, presenter: Any | None) -> None:
        if presenter is not None:
            mirror_state(presenter.state, self.state)

    def restart(self, is_3d: bool | None = None) -> None:
        self._reset(self.is_3d if is_3d is None else is_3d)

    def say(self, text: str) -> None:
        self._publish({"panel": json.dumps({"title": self.hub.label, "note": text})}, {})

    def _legend(self, kind: Any, vr: tuple | None) -> None:
        """The field layer's colour bar in words (the full view's legend), as HTML."""
        from server.live.legend import field_legend

        text = field_legend(kind, vr, self.field.d_clip)
        self.legend = {"kind": kind.value, "range": None if vr is None else
                       [float(vr[0]), float(vr[1])],
                       "html": re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", text)}

    def render(self, fr: Frame, label: str, camera: tuple | None, now: float) -> None:
        """One message for every page: the parts that changed since the last (none while
        nothing moves: a paused run costs the pages nothing)."""
        if fr.scenario.is_3d != self.is_3d:
            self.restart(fr.scenario.is_3d)
        parts: dict[str, str] = {}
        tiles: dict[str, str] = {}
        if not self.is_3d:
            self.field.update(fr)
            tiles = self.sink.take()
            key = (fr.world_version, fr.run_version, self.state.presenter)
            if key != self.world_key:
                self.world_key = key
                parts["world"] = json.dumps(world_message(fr, self.state))
        parts["d"] = json.dumps(dynamic_message(fr, self.state, camera, self._shown(),
                                                self.is_3d))
        if now - self._panel_t >= PANEL_S:
            self._panel_t = now
            parts["panel"] = json.dumps(panel_message(fr, label, self.legend))
        parts = {k: v for k, v in parts.items() if self.last.get(k) != v}
        if not parts and not tiles:
            return
        self.messages += 1
        self._publish(parts, tiles)

    def _shown(self) -> list[str]:
        return sorted(n for n, t in self.sink.tiles.items() if t.visible)

    def _publish(self, parts: dict[str, str], tiles: dict[str, str]) -> None:
        """Offer the parts to every page; kept as the newest for pages that come later
        (under the lock `subscribe` reads them under)."""
        with self._lock:
            self.last.update(parts)
            self.tiles_json.update(tiles)
            subs = list(self.subs)
        for s in subs:
            s.offer(parts, tiles)


def lite_feeds(live: Any) -> list[LiteFeed]:
    return [f for h in list(live.follow_hubs.values())
            if (f := getattr(h, "lite", None)) is not None]


def feed_for(hub: Any) -> LiteFeed:
    """The hub's light feed, made on first use."""
    with hub.live.follow_lock:
        if getattr(hub, "lite", None) is None:
            hub.lite = LiteFeed(hub)
        return hub.lite


def world_message(fr: Frame, state: ViewState) -> dict[str, Any]:
    """What changes only with the world or the runs: the map, the obstacles' outlines
    (moving ones at t = 0), start, goal and the palette."""
    sc = fr.scenario
    m = sc.map
    pal = palette(state)
    tol = render.PX_TOL * pixel_m(fr)  # the whole map's drawing tolerance
    obstacles = []
    for i, o in enumerate(sc.obstacles):
        geom = obstacle_geometry(o)
        if geom.is_empty or o.kind == "raster":  # a raster's cells are in the ground image
            continue
        g = geom.simplify(tol, preserve_topology=True)
        rings = [_xy(np.asarray(r.coords)) for r in
                 shapely.get_rings(shapely.get_parts(g))]
        c = geom.centroid
        moving = bool(getattr(o, "moving", False))
        obstacles.append({"i": i, "rings": rings, "c": [round(c.x, 2), round(c.y, 2)],
                          "v": [float(v) for v in o.velocity] if moving else None})
    st, g = sc.start, sc.goal
    return {"w": m.width, "h": m.height, "name": sc.name, "size": map_size(sc),
            "obstacles": obstacles,
            "start": [st.x, st.y, st.heading], "goal": [g.x, g.y, g.tolerance],
            "horizon_s": fr.horizon_s,
            "palette": {"static": _hex(pal.static), "moving": _hex(pal.moving),
                        "opacity": pal.fill_opacity, "outline": _hex(pal.outline),
                        "arrow": _hex(pal.mover_arrow), "ghosts": _hex(pal.ghosts),
                        "border": _hex(pal.border), "start": _hex(pal.start),
                        "goal": _hex(pal.goal), "plan": _hex(pal.plan),
                        "sonar": _hex(pal.sonar), "hit": _hex(pal.hit),
                        "runs": [_hex(pal.run(j)) for j in range(len(fr.runs))],
                        "line": pal.line_scale}}


def view_box(cx: float, cy: float, span: float) -> list[float]:
    return [round(cx, 3), round(cy, 3), round(span, 3)]


def dynamic_message(fr: Frame, state: ViewState, camera: tuple | None, shown: list[str],
                    is_3d: bool) -> dict[str, Any]:
    """What changes as the run plays: the runs, the movers' time, the cameras, the
    layers' switches and which ground tiles show."""
    m = fr.scenario.map
    tol = render.PX_TOL * pixel_m(fr)
    runs = []
    for r in fr.runs:
        x, y, psi = drawn_pose(fr, r)
        trail = render.simplified(r.trail, tol)
        runs.append({"planner": r.planner, "status": r.status, "x": round(x, 3),
                     "y": round(y, 3), "psi": round(psi, 4),
                     "trail": _xy(trail) if len(trail) else [],
                     "pred": _xy(r.predicted) if r.predicted is not None else None})
    own = (m.width / 2, m.height / 2, whole_span(fr))  # "the whole map (your own)"
    cam = None
    if camera is not None:  # top-down: the look-at point, the height of map in view
        pos, look, fov = camera
        dist = float(np.linalg.norm(np.asarray(pos) - np.asarray(look)))
        cam = view_box(float(look[0]), float(look[1]),
                       2.0 * dist * math.tan((fov or FOV) / 2))
    return {"t": round(drawn_time(fr), 3), "playing": fr.playing, "is_3d": is_3d,
            "runs": runs, "sonar": fr.scenario.sensing.sonar_range,
            "show": {"predicted": state.show_predicted, "sonar": state.show_sonar,
                     "trail": state.show_trail, "numbers": state.show_numbers},
            "camera": cam, "own_camera": view_box(*own), "tiles": shown}


def panel_message(fr: Frame, label: str, legend: dict | None) -> dict[str, Any]:
    """The panel's texts: the title, the status line, the read-outs, the field legend."""
    return {"title": label, "status": status_text(fr, label).replace("**", "")
            .replace("`", ""), "readouts": readout_rows(fr.readouts), "legend": legend}
