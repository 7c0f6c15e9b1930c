"""The viser live view and editor: one `ClientView` per browser tab, each on its own
`Session`.

Threads: viser calls our `async` callbacks on its event loop; they only record what the
user did and queue the work, which one worker thread per tab carries out in order (so a
slow edit never blocks viser's loop and drag phases never overtake each other). One
render thread per tab takes a `Session.frame()` `fps` times a second (12.5 by default:
a software-rendered browser redraws the whole map for every batch, so fewer batches
leave it time to answer the pointer) and lets every layer (field, world, runs, sonar,
candidates) send what changed, in one batch; the panel's texts are refreshed 4 times a
second and the plot once a second. A tick waits at most `LOCK_WAIT_S` for a planner step
to release the session (a large map's field update can hold it for a second) and
otherwise draws on from its last snapshot, poses extrapolated.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from planner.contract.scenario import Scenario, ScenarioError
from planner.planners.base import ParamError
from planner.world.geometry import obstacle_geometry
from server.api.middleware import accepted_hosts
from server.live import render, rest_jobs, roles
from server.live.guard import guarded_viser
from server.live.layers import Z_MARK, ViewState, camera_view, draw_tol
from server.live.layers.candidates import CandidatesLayer
from server.live.layers.current import beyond_layers
from server.live.layers.field import FieldLayer
from server.live.layers.runs import RunsLayer
from server.live.layers.sonar import SonarLayer
from server.live.layers.world import WorldLayer, knob_xy
from server.live.panel import Panel
from server.live.tools import DRAFT, TOOLS, Tool
from server.session.frame import Frame
from server.session.classroom import Classroom
from server.session.manager import SessionManager
from server.session.session import Session
from server.session.shares import Shares

PANEL_PERIOD_S = 0.25  # the panel's texts are refreshed at most this often
PLOT_PERIOD_S = 1.0
LOCK_WAIT_S = 0.01  # a render tick waits this long for a planner step to end, then draws on
BOUND_HOSTS = object()  # LiveServer(hosts=...) default: the names of the address it binds


class LiveServer:
    """The viser server, the session manager and one view per connected tab.

    `submit_job(body) -> dict` (optional) queues a REST batch job in-process and returns
    the job as `GET /api/jobs/{id}` shows it; `rest_url` is where its link points."""

    def __init__(self, manager: SessionManager, host: str = "127.0.0.1", port: int = 8080,
                 fps: float = 12.5, rest_url: str | None = None,
                 submit_job: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
                 hosts: frozenset[str] | None | object = BOUND_HOSTS,
                 classroom: Classroom | None = None, shares: Shares | None = None):
        self.manager = manager
        self.classroom = classroom or Classroom()  # classes and share links: roles.py
        self.shares = shares or Shares()
        # the Host names (and websocket Origins) the port answers, by the API's rule
        # (server.api.middleware.accepted_hosts; None: any); by default the bound host's
        self.hosts = accepted_hosts(host) if hosts is BOUND_HOSTS else hosts
        self.host, self.requested_port = host, port
        self.fps = fps
        self.rest_url = rest_url
        self.submit_job = submit_job
        self.server: viser.ViserServer | None = None
        self.views: dict[int, ClientView] = {}

    @property
    def port(self) -> int:
        return self.server.get_port() if self.server else self.requested_port

    def start(self) -> None:
        srv = guarded_viser(self.hosts, host=self.host, port=self.requested_port,
                            label="AUV sandbox", verbose=False)
        self.server = srv
        srv.gui.configure_theme(control_layout="fixed", control_width="large",
                                show_logo=False, show_share_button=False,
                                brand_color=(20, 110, 160))
        srv.scene.set_up_direction("+z")
        srv.scene.configure_environment_map(hdri=None)
        srv.scene.configure_default_lights(cast_shadow=False)
        srv.scene.world_axes.visible = False

        @srv.on_client_connect
        def _connect(client: viser.ClientHandle) -> None:
            roles.connect(self, client)  # own tab, fork, follower, student: roles.py

        @srv.on_client_disconnect
        def _disconnect(client: viser.ClientHandle) -> None:
            roles.disconnect(self, client)

    def stop(self) -> None:
        for view in list(self.views.values()):
            view.close()
        self.views.clear()
        if self.server is not None:
            self.server.stop()
            self.server = None

    def frames_sent(self) -> int:
        return sum(v.frames_sent for v in self.views.values())

    def ticks(self) -> int:
        return sum(v.tick_count for v in self.views.values())

    def tick_ms(self) -> dict[str, float]:
        """Wall time (median, p95, max) and CPU (thread) time (median) of the render
        loops' last 200 ticks of each tab, ms."""
        wall = sorted(w for v in list(self.views.values()) for w, _ in list(v.ticks))
        cpu = sorted(c for v in list(self.views.values()) for _, c in list(v.ticks))
        if not wall:
            return {"wall": 0.0, "wall_p95": 0.0, "wall_max": 0.0, "cpu": 0.0}
        return {"wall": wall[len(wall) // 2], "wall_p95": wall[int(0.95 * (len(wall) - 1))],
                "wall_max": wall[-1], "cpu": cpu[len(cpu) // 2]}


class ClientView:
    """The map, the editor and the panel of one browser tab, on one session."""

    def __init__(self, live: LiveServer, client: viser.ClientHandle, session: Session):
        self.live, self.client, self.session = live, client, session
        self.scene = client.scene
        self.closed = False
        self.api_token: str | None = None  # AUV_API_TOKEN once this tab gave it
        self.frames_sent = 0
        self.ticks: deque[tuple[float, float]] = deque(maxlen=200)  # (wall, cpu) ms
        self.tick_count = 0
        self.state = ViewState()
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._frame, self._frame_t = session.frame(), time.perf_counter()
        self.tool = TOOLS[Tool.SELECT](self)
        self._drag: dict[str, Any] = {}
        self._camera_updates = 0
        self.panel = Panel(self, self._frame)
        self.layers = [
            FieldLayer(self.scene, self.state, self._ground_drag, self.panel.legend),
            WorldLayer(self.scene, self.state, self._obstacle_drag, self._marker_drag),
            RunsLayer(self.scene, self.state),
            SonarLayer(self.scene, self.state),
            CandidatesLayer(self.scene, self.state),
            *beyond_layers(self.scene, self.panel.beyond),
        ]
        self.field_layer, self.cand_layer = self.layers[0], self.layers[4]
        session.runs.subscribe(self._on_session_event)

        @self.scene.on_click()
        async def _(e: viser.SceneClickEvent) -> None:
            xy = _ground(e.ray_origin, e.ray_direction)
            if xy is not None:
                self.submit(lambda: self._click(*xy))

        @client.camera.on_update
        async def _(cam) -> None:
            self._camera_updates += 1
            if self._camera_updates > 3 and self._camera_off(cam):
                self.set_camera()

        self.set_camera()
        self._worker = threading.Thread(target=self._work, name="view-worker", daemon=True)
        self._worker.start()
        self._render = threading.Thread(target=self._render_loop, name="view-render",
                                        daemon=True)
        self._render.start()

    # -- plumbing -------------------------------------------------------------------------
    def close(self) -> None:
        self.closed = True
        self._jobs.put(None)

    def submit(self, fn: Callable[[], None]) -> None:
        self._jobs.put(fn)

    def frame(self, field: bool = False, candidates: bool = False,
              wait: float | None = None, arrival: bool = True) -> Frame:
        """A fresh snapshot of the session (the only read of its live state). With `wait`
        (the render loop), if a planner step holds the session longer than that, the last
        snapshot moved on in time instead (poses are extrapolated from it)."""
        now = time.perf_counter()
        fr = self.session.frame(field=field, candidates=candidates, wait=wait,
                                arrival=arrival)
        if fr is None:
            prev = self._frame
            fr = dataclasses.replace(prev, since_step=prev.since_step + now - self._frame_t,
                                     field=None, candidates=None)
        self._frame, self._frame_t = fr, now
        return fr

    @property
    def scenario(self) -> Scenario:
        return self._frame.scenario

    def _work(self) -> None:
        while True:
            fn = self._jobs.get()
            if fn is None or self.closed:
                return
            try:
                self.frame()
                fn()
            except ScenarioError as exc:
                self.notify("Edit refused", "; ".join(self.name_obstacles(e)
                                                      for e in exc.errors), "red")
            except ParamError as exc:
                self.notify("Parameter refused", str(exc), "red")
            except Exception as exc:  # show it rather than lose the tab's worker
                self.notify("Error", f"{type(exc).__name__}: {exc}", "red")

    def name_obstacles(self, text: str) -> str:
        """`obstacles[3]` in a message followed by what and where it is, as on the map."""
        return re.sub(r"obstacles\[(\d+)\]", lambda m: f"{m.group(0)} (#{m.group(1)}, "
                      f"{self.session.world.describe_obstacle(int(m.group(1)))})", text, count=3)

    def notify(self, title: str, body: str, color: str = "blue",
               auto_close: float | None = 6.0) -> None:
        try:
            self.client.add_notification(title, body, color=color,
                                         auto_close_seconds=auto_close)
        except Exception:
            pass

    def _on_session_event(self, event: str) -> None:
        if event == "infeasible":
            return  # shown in the readouts; a notification per step would flood the page
        colour = {"reached": "green", "collided": "red"}.get(event, "orange")
        title = {"reached": "Goal reached", "collided": "Collision", "timeout": "Time up",
                 "error": "Planner failed"}.get(event, event)
        self.notify(title, self.session.frame().message, colour, auto_close=None)

    # -- files, REST ----------------------------------------------------------------------
    def after_load(self) -> None:
        self.state.selected = None
        self.tool.cancel()
        fr = self.frame()
        self.panel.show_selection()
        self.panel.sync_inputs(fr)
        self.set_camera()

    def upload(self, name: str, content: bytes) -> None:
        try:
            sc = self.session.world.load_text(content)
        except ScenarioError as exc:
            reasons = "\n".join(f"- `{e}`" for e in exc.errors[:12])
            self.notify(f"Upload refused: {name}", "The file is not a valid scenario; the "
                        f"current world is kept.\n{reasons}", "red", auto_close=None)
            self.panel.rest_md.content = f"**Upload refused ({name}):**\n{reasons}"
            return
        self.panel.rest_md.content = ""
        self.after_load()
        self.notify("Loaded", f"{name}: {sc.name}", "green")

    def download(self) -> None:
        text = self.session.world.dumps()
        name = self.scenario.name or "scenario"
        self.client.send_file_download(f"{name}.json", text.encode("utf-8"),
                                       save_immediately=True)

    def send_job(self) -> None:
        """Queue this world with this tab's planners as a REST batch job, in-process, and
        show its status until it ends (server/live/rest_jobs.py)."""
        rest_jobs.send(self)

    # -- camera ---------------------------------------------------------------------------
    def _camera_goal(self) -> tuple[np.ndarray, np.ndarray]:
        cx, cy, span = camera_view(self._frame, self.state)
        dist = span / (2 * math.tan(math.radians(16) / 2))
        return np.array([cx, cy - 0.1, dist]), np.array([cx, cy, 0.0])

    def set_camera(self) -> None:
        pos, look = self._camera_goal()
        cam = self.client.camera
        with self.client.atomic():
            cam.fov = math.radians(16)
            # the narrow view puts the camera 3.6 map-heights up: past viser's default far
            # plane (1,000 m) for a map over ~270 m, which would then draw nothing
            far = max(1000.0, 2.0 * float(pos[2]))
            if cam.far != far:
                cam.far = far
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(pos)
            cam.look_at = tuple(look)

    def _camera_off(self, cam) -> bool:
        pos, look = self._camera_goal()
        return (np.linalg.norm(np.asarray(cam.position) - pos) > 0.02 * pos[2]
                or np.linalg.norm(np.asarray(cam.look_at) - look) > 0.02 * pos[2])

    # -- tools and drafts -----------------------------------------------------------------
    def set_tool(self, tool: Tool) -> None:
        self.tool.cancel()
        self.tool = TOOLS[tool](self)
        self.panel.tool_hint.content = self.tool.hint

    def _click(self, x: float, y: float) -> None:
        m = self.scenario.map
        if 0 <= x <= m.width and 0 <= y <= m.height:
            self.tool.click(x, y)

    def hit(self, x: float, y: float) -> int | None:
        """The topmost polygon or circle within ~1 % of the map of (x, y), where it is now."""
        from shapely.geometry import Point

        fr = self._frame
        sc, t, p = fr.scenario, fr.main.t, Point(x, y)
        tol = 0.01 * max(sc.map.width, sc.map.height)
        for i in range(len(sc.obstacles) - 1, -1, -1):
            o = sc.obstacles[i]
            if o.kind != "raster" and obstacle_geometry(o, t).distance(p) <= tol:
                return i
        return None

    def draw_polyline(self, pts: list[tuple[float, float]]) -> None:
        a = np.asarray(pts, float).reshape(-1, 2)
        self.scene.add_line_segments("/draft", render.polyline_segments(a, Z_MARK), DRAFT,
                                     thickness=3.0, thickness_units="screen")
        self.scene.add_point_cloud(
            "/draft_pts", np.column_stack([a, np.full(len(a), Z_MARK)]).astype(np.float32),
            colors=DRAFT, point_size=0.012 * self.scenario.map.width, point_shape="circle")

    def draw_ring(self, c: tuple[float, float], r: float, label: str | None) -> None:
        self.scene.add_line_segments("/draft", render.ring_segments(
            max(r, 1e-3), z=Z_MARK, tol=draw_tol(self._frame, self.state))
            + np.array([c[0], c[1], 0], np.float32), DRAFT,
                                     thickness=3.0, thickness_units="screen")
        self.scene.add_label("/draft_label", label or "", position=(c[0] + r, c[1], Z_MARK),
                             visible=label is not None, anchor="center-left")

    def clear_draft(self) -> None:
        for name in ("/draft", "/draft_pts", "/draft_label"):
            self.scene.add_line_segments(name, np.zeros((1, 2, 3), np.float32), DRAFT,
                                         visible=False)

    def _obstacle_drag(self, index: int):
        async def cb(e: viser.SceneNodeDragEvent) -> None:
            if not isinstance(self.tool, TOOLS[Tool.SELECT]):
                return
            key = f"obst{index}"
            st = self._drag.setdefault(key, {"grab": e.start_position,
                                             "base": tuple(e.target.position)})
            dx = e.end_position[0] - st["grab"][0]
            dy = e.end_position[1] - st["grab"][1]
            bx, by, _ = st["base"]
            e.target.position = (bx + dx, by + dy, 0.0)
            if e.phase == "end":
                self._drag.pop(key, None)
                self.state.selected = index

                def commit() -> None:
                    before = self.session.frame().world_version
                    try:
                        self.session.world.move_obstacle(index, dx, dy)
                    finally:
                        if self.frame().world_version == before:  # refused: drawn back
                            e.target.position = (bx, by, 0.0)
                        self.panel.show_selection()
                self.submit(commit)
        return cb

    def _marker_drag(self, which: str):
        async def cb(e: viser.SceneNodeDragEvent) -> None:
            x, y = e.end_position[0], e.end_position[1]
            m = self.scenario.map
            x, y = min(max(x, 0.0), m.width), min(max(y, 0.0), m.height)
            e.target.position = (x, y, 0.0)
            if e.phase != "end":
                return
            s = self.session

            def commit() -> None:
                before = self.session.frame().world_version
                try:
                    if which == "start":
                        s.world.set_start(x, y)
                    elif which == "goal":
                        s.world.set_goal(x, y)
                    else:
                        st = self.scenario.start
                        s.world.set_start(st.x, st.y, math.atan2(y - st.y, x - st.x))
                finally:  # a refused drag is drawn back where it was
                    sc = self.frame().scenario
                    if sc is not None and self._frame.world_version == before:
                        st = sc.start
                        back = {"start": (st.x, st.y), "goal": (sc.goal.x, sc.goal.y),
                                "heading": knob_xy(sc, st.x, st.y, st.heading)}[which]
                        e.target.position = (back[0], back[1], 0.0)
            self.submit(commit)
        return cb

    async def _ground_drag(self, e: viser.SceneNodeDragEvent) -> None:
        await self.tool.ground_drag(e)

    # -- the render loop ------------------------------------------------------------------
    def _render_loop(self) -> None:
        period = 1.0 / self.live.fps
        tick, plot_time, panel_time = 0, 0.0, 0.0
        while not self.closed:
            t0, c0 = time.perf_counter(), time.thread_time()
            s = self.session
            if s.closed:
                self.panel.status_md.content = "**This session has ended (idle). Reload the page.**"
                return
            try:
                prev = self._frame
                fr = self.frame(field=self.field_layer.wants_field(prev),
                                arrival=self.field_layer.wants_arrival(),
                                candidates=self.cand_layer.wants_candidates(prev),
                                wait=LOCK_WAIT_S)
                with self.client.atomic():
                    sent = [layer.update(fr) for layer in self.layers]
                    if t0 - panel_time >= PANEL_PERIOD_S:
                        panel_time = t0
                        plot = t0 - plot_time >= PLOT_PERIOD_S
                        plot_time = t0 if plot else plot_time
                        self.panel.update(fr, plot)
                if any(sent):
                    self.frames_sent += 1
                self.ticks.append(((time.perf_counter() - t0) * 1e3,
                                   (time.thread_time() - c0) * 1e3))
                self.tick_count += 1
            except Exception as exc:  # keep rendering; a broken frame must not kill the tab
                if self.closed or s.closed:
                    return
                self.panel.status_md.content = f"Render error: {type(exc).__name__}: {exc}"
                time.sleep(0.5)
            tick += 1
            time.sleep(max(0.0, period - (time.perf_counter() - t0)))


def _ground(origin, direction) -> tuple[float, float] | None:
    oz, dz = origin[2], direction[2]
    if abs(dz) < 1e-9:
        return None
    t = -oz / dz
    return (origin[0] + t * direction[0], origin[1] + t * direction[1])
