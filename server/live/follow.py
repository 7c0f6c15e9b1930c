"""Follow links: read-only views of another tab's session, all drawn from one simulation.

A follower has no session and no simulation of its own. One `FollowHub` per followed
session (or per class, following whoever presents it) takes ONE `Session.frame()` per
tick, at the server's frame rate, and lets every follower's layers draw it: the same
world, runs and playback as the presenter's tab, with the presenter's layer choices
(field, overlays, inside-one-step) and, by default, the presenter's camera ("Follow the
presenter's camera", a switch on the follower's panel). Nothing a follower does reaches
the session: the map's drag handlers are inert and the panel has no intent.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from server.live.layers import ViewState, camera_view
from server.live.layers.candidates import CandidatesLayer
from server.live.layers.current import beyond_layers
from server.live.layers.field import FieldLayer, ImageMemo
from server.live.layers.overlays import Overlays
from server.live.layers.runs import RunsLayer
from server.live.layers.sonar import SonarLayer
from server.live.layers.world import WorldLayer
from server.live.layers3d.field import FieldLayer3D
from server.live.layers3d.runs import RunsLayer3D
from server.live.layers3d.world import WorldLayer3D
from server.live.view3d import Preset, camera_pose
from server.session.frame import Frame

PANEL_PERIOD_S = 0.25
LOCK_WAIT_S = 0.01  # as the tabs' render loops: never wait out a long planner step
FOV = np.radians(16.0)


def _inert(*_a: Any) -> Callable:
    async def ignore(_e: Any) -> None:
        return None
    return ignore


async def _ignore(_e: Any) -> None:
    return None


class _Controls:
    """What the beyond-the-paper layers read of a panel: the overlays' switches (copied
    from the presenter's) and a legend sink."""

    def __init__(self, on_legend: Callable[[str], None]):
        self.overlays = Overlays()
        self.current_legend = on_legend


class Follower:
    """One follower tab: its layers, its little panel and its camera."""

    owns_session = False

    def __init__(self, hub: FollowHub, client: Any):
        self.hub, self.client, self.scene = hub, client, client.scene
        self.closed = False
        self.frames_sent = 0
        self.tick_count = 0
        self.ticks: deque[tuple[float, float]] = deque(maxlen=200)
        self.session = None  # none of its own (LiveServer.stats and disconnect read it)
        gui = client.gui
        self.title_md = gui.add_markdown("**Following** ... (read only)")
        self.follow_cam = gui.add_checkbox("Follow the presenter's camera", True,
                                           hint="Off: the whole map, as your own tab")
        self.camera_md = gui.add_markdown("Camera: the presenter's.")

        @self.follow_cam.on_update
        async def _(_e) -> None:  # said by the server: what the camera follows now
            self.camera_md.content = ("Camera: the presenter's." if self.follow_cam.value
                                      else "Camera: the whole map (your own).")
        self.status_md = gui.add_markdown("")
        self.readout_md = gui.add_markdown("")
        self.legend_md = gui.add_markdown("")
        self._panel_t = 0.0
        self._texts: dict[str, str] = {}
        self._build_layers(False)

    def _build_layers(self, is_3d: bool) -> None:
        """The 2D view's layers, or a 3D world's (as ClientView chooses them)."""
        self.is_3d = is_3d
        self.state = ViewState()
        self.controls = _Controls(lambda text: None)
        if is_3d:  # the barrier's slice at the vehicle's depth, the world and runs in 3D
            self.field_layer = FieldLayer3D(self.scene, self.state)
            self.cand_layer = None
            self.layers = [self.field_layer, WorldLayer3D(self.scene, self.state),
                           RunsLayer3D(self.scene, self.state)]
            return
        self.field_layer = FieldLayer(self.scene, self.state, _ignore, lambda k, vr: None,
                                      memo=self.hub.images,
                                      period=self.hub.live.budget.field_period)
        self.cand_layer = CandidatesLayer(self.scene, self.state)
        self.layers = [self.field_layer,
                       WorldLayer(self.scene, self.state, _inert, _inert),
                       RunsLayer(self.scene, self.state), SonarLayer(self.scene, self.state),
                       self.cand_layer, *beyond_layers(self.scene, self.controls)]

    def restart(self, is_3d: bool | None = None) -> None:
        """The followed session changed (a new presenter, or a world of the other kind):
        draw everything afresh."""
        self.scene.reset()
        self._build_layers(self.is_3d if is_3d is None else is_3d)

    def wants(self, prev: Frame | None) -> tuple[bool, bool, bool]:
        """(field, arrival, candidates): what this follower's layers draw of a frame."""
        if self.is_3d:  # (the first frame without the field: the next tick asks for it)
            return prev is not None and self.field_layer.wants_field(prev), False, False
        return (self.field_layer.wants_field(prev), self.field_layer.wants_arrival(),
                self.cand_layer.wants_candidates(prev))

    def close(self) -> None:
        self.closed = True
        self.hub.remove(self)

    def say(self, text: str) -> None:
        self._text(self.status_md, "status", text)

    def _text(self, handle: Any, key: str, text: str) -> None:
        if self._texts.get(key) != text:
            self._texts[key] = text
            handle.content = text

    def mirror(self, presenter: Any | None) -> None:
        """The presenter's layer choices (field, switches, overlays) for this tab."""
        if presenter is None:
            return
        mirror_state(presenter.state, self.state)
        beyond = getattr(getattr(presenter, "panel", None), "beyond", None)
        ov = getattr(beyond, "overlays", None)
        if ov is not None and ov.chosen != self.controls.overlays.chosen:
            self.controls.overlays.chosen = dict(ov.chosen)
            self.controls.overlays.version += 1

    def render(self, fr: Frame, label: str, camera: tuple | None, now: float) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        if fr.scenario.is_3d != self.is_3d:
            self.restart(fr.scenario.is_3d)
        with self.client.atomic():
            sent = [layer.update(fr) for layer in self.layers]
            self._camera(fr, camera)
            if now - self._panel_t >= PANEL_PERIOD_S:
                self._panel_t = now
                self._panel(fr, label)
        if any(sent):
            self.frames_sent += 1
        self.tick_count += 1
        self.ticks.append(((time.perf_counter() - t0) * 1e3,
                           (time.thread_time() - c0) * 1e3))

    def _panel(self, fr: Frame, label: str) -> None:
        from server.live.text import readout_text, status_text

        self._text(self.title_md, "title", f"**Following {label}** · read only: the "
                   "presenter's world, runs and playback")
        self._text(self.status_md, "status", status_text(fr, label))
        self._text(self.readout_md, "readout", readout_text(fr.readouts))

    def _camera(self, fr: Frame, presenter_cam: tuple | None) -> None:
        """The presenter's camera when following it (and known), else the whole map (or
        the inside-one-step zoom) as a tab of one's own shows it."""
        if self.follow_cam.value and presenter_cam is not None:
            pos, look, fov = presenter_cam
        elif self.is_3d:  # the 3D view's oblique preset, as a tab of one's own opens
            pos, look, _far = camera_pose(fr, Preset.OBLIQUE)
            pos, look, fov = np.asarray(pos), np.asarray(look), FOV
        else:
            cx, cy, span = camera_view(fr, self.state)
            dist = span / (2 * np.tan(FOV / 2))
            pos, look, fov = np.array([cx, cy - 0.1, dist]), np.array([cx, cy, 0.0]), FOV
        cam = self.client.camera
        tol = 1e-3 * max(1.0, float(np.asarray(pos)[2]))
        if (np.linalg.norm(np.asarray(cam.position) - pos) > tol
                or np.linalg.norm(np.asarray(cam.look_at) - look) > tol
                or abs(cam.fov - fov) > 1e-4):
            cam.fov = float(fov)
            far = max(1000.0, 2.0 * float(np.asarray(pos)[2]))
            if cam.far != far:
                cam.far = far
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(float(v) for v in pos)
            cam.look_at = tuple(float(v) for v in look)


def mirror_state(src: ViewState, dst: ViewState) -> bool:
    """Copy the presenter's choices (all but its selection) onto a follower's state;
    whether any changed (then `dst.changed()` was called)."""
    changed = False
    for f in dataclasses.fields(ViewState):
        if f.name in ("version", "selected"):
            continue
        v = getattr(src, f.name)
        if getattr(dst, f.name) != v:
            setattr(dst, f.name, v)
            changed = True
    if changed:
        dst.changed()
    return changed


def presenter_camera(presenter: Any | None) -> tuple | None:
    """The presenter tab's camera (position, look-at, vertical fov), or None."""
    if presenter is None:
        return None
    c = presenter.client.camera
    return np.asarray(c.position, float), np.asarray(c.look_at, float), c.fov


class FollowHub:
    """The followers of one target (a session id, or a class's presenter) and the one
    thread that draws the target's frames for all of them."""

    def __init__(self, live: Any, key: str, resolve: Callable[[], Any], label: str):
        self.live, self.key, self._resolve, self.label = live, key, resolve, label
        self.followers: list[Follower] = []
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._frame_t = 0.0
        self._target_id: str | None = None
        self.frames_taken = 0  # Session.frame() calls: one per tick, whatever the followers
        self.images = ImageMemo()  # and one ground image a frame for all of them
        self._thread: threading.Thread | None = None

    def add(self, f: Follower) -> None:
        with self._lock:
            if f not in self.followers:
                self.followers.append(f)
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._loop, daemon=True,
                                                name=f"follow-{self.key}")
                self._thread.start()

    def remove(self, f: Follower) -> None:
        with self._lock:
            if f in self.followers:
                self.followers.remove(f)

    def presenter(self, session: Any) -> Any | None:
        """The tab that owns the followed session (its layer choices and camera)."""
        for v in list(self.live.views.values()):
            if getattr(v, "owns_session", True) and getattr(v, "session", None) is session:
                return v
        return None

    def _take(self, session: Any, followers: list[Follower]) -> Frame:
        prev = self._frame
        wants = [f.wants(prev) for f in followers]
        want_field, want_arrival, want_cands = (any(w[i] for w in wants) for i in range(3))
        now = time.perf_counter()
        fr = session.frame(field=want_field, arrival=want_arrival, candidates=want_cands,
                           wait=LOCK_WAIT_S if prev is not None else None)  # a first: waited
        if fr is None:  # a planner step holds the session: the last frame, moved on
            fr = dataclasses.replace(prev, since_step=prev.since_step + now - self._frame_t,
                                     field=None, candidates=None)
        else:
            self.frames_taken += 1
        self._frame, self._frame_t = fr, now
        return fr

    def _loop(self) -> None:
        while True:
            t0 = time.perf_counter()
            with self._lock:
                followers = [f for f in self.followers if not f.closed]
                if not followers:
                    self._thread = None
                    return
            try:
                self._tick(followers, t0)
            except Exception as exc:  # keep drawing; a broken frame must not end the hub
                for f in followers:
                    f.say(f"Render error: {type(exc).__name__}: {exc}")
                time.sleep(0.5)
            period = self.live.budget.period()  # shared by the tabs: live/pacing.py
            time.sleep(max(0.0, period - (time.perf_counter() - t0)))

    def _tick(self, followers: list[Follower], now: float) -> None:
        session = self._resolve()
        if session is None or session.closed:
            self._frame = None
            for f in followers:
                f.say(f"**{self.label}** is not presenting now: this view shows it again "
                      "as soon as it does.")
            time.sleep(0.5)
            return
        if session.id != self._target_id:
            if self._target_id is not None:
                for f in followers:
                    f.restart()
            self._target_id, self._frame = session.id, None
        presenter = self.presenter(session)
        for f in followers:
            f.mirror(presenter)
        fr = self._take(session, followers)
        cam = presenter_camera(presenter)
        for f in followers:
            if not f.closed:
                f.render(fr, self.label, cam, now)


def hub_for(live: Any, role: Any) -> FollowHub:
    """The hub drawing `role`'s target (follow SESSION, or follow-class CODE), made on
    first use; raises ClassError / ScenarioError for an unknown target."""
    from planner.contract.scenario import ScenarioError

    hubs: dict[str, FollowHub] = live.follow_hubs
    if role.kind == "follow-class":
        c = live.classroom.get(role.arg)  # ClassError if unknown
        key = f"class/{c.code}"

        def resolve():
            sid = c.presenter
            try:
                return live.manager.get(sid) if sid else None
            except KeyError:
                return None
        label = f"class {c.code}"
    else:
        try:
            target = live.manager.get(role.arg)
        except KeyError:
            raise ScenarioError([f"follow: no open tab '{role.arg[:20]}' on this server "
                                 "(it was closed, or the server restarted)"]) from None
        key = f"session/{target.id}"

        def resolve():
            return None if target.closed else target
        label = f"tab {target.id}"
    with live.follow_lock:
        hub = hubs.get(key)
        if hub is None:
            hub = hubs[key] = FollowHub(live, key, resolve, label)
    return hub


def attach(live: Any, client: Any, role: Any) -> Follower:
    """A follower tab for `role` (follow SESSION, or follow-class CODE); raises
    ClassError / KeyError-as-ScenarioError for an unknown target."""
    hub = hub_for(live, role)
    follower = Follower(hub, client)
    live.views[client.client_id] = follower
    hub.add(follower)
    return follower
