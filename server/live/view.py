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
import importlib.util
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import viser

from planner.contract.scenario import Scenario, ScenarioError
from planner.planners.base import ParamError
from server.api.middleware import accepted_hosts
from server.live import roles
from server.live.camera import Camera
from server.live.editor import MapEditor
from server.live.files import WorldFiles
from server.live.guard import guarded_viser
from server.live.layers import ViewState
from server.live.layers.candidates import CandidatesLayer
from server.live.layers.current import beyond_layers
from server.live.layers.field import FieldLayer
from server.live.layers.probe import ProbeLayer
from server.live.layers.runs import RunsLayer
from server.live.layers.sonar import SonarLayer
from server.live.layers.world import WorldLayer
from server.live.links import handshake
from server.live.notices import Notices
from server.live.pacing import RenderBudget
from server.live.panel import Panel
from server.live.presenter import options as presenter_options
from server.live.view3d import View3D
from server.session.classroom import Classroom
from server.session.frame import Frame
from server.session.manager import SessionManager
from server.session.session import Session
from server.session.shares import Shares


def _optional_imports_absent(names: tuple[str, ...] = ("cv2", "pillow_heif")) -> None:
    """viser encodes every image with OpenCV when `import cv2` works, else with imageio,
    whose Pillow plugin tries `pillow_heif` twice an image: absent, each import searched
    the path anew (together 8 % of a loaded server's CPU, py-spy on 30 playing tabs).
    Recorded once as absent (None in sys.modules), each later import fails at once
    with ModuleNotFoundError, which both catch."""
    for name in names:
        if name not in sys.modules and importlib.util.find_spec(name) is None:
            sys.modules[name] = None  # type: ignore[assignment]


_optional_imports_absent()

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
        # the Host names (and websocket Origins) the port answers, by the API's rule
        # (server.api.middleware.accepted_hosts; None: any); by default the bound host's
        self.hosts = accepted_hosts(host) if hosts is BOUND_HOSTS else hosts
        self.classroom = classroom or Classroom()  # classes and share links: roles.py
        self.shares = shares or Shares()
        self.follow_hubs: dict[str, Any] = {}  # follow.py: one hub per followed session
        self.follow_lock = threading.Lock()
        self.warmup: Any = None  # the kernels' background compile (server/warmup.py)
        self.budget = RenderBudget(self)  # each tab's batch period (pacing.py)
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
            roles.connect(self, client, ClientView)  # own, fork, follower, class: roles.py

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
    """One browser tab on one session: the composition of its parts (the panel, the
    map's layers, the editor, the camera, the notices, the files), the worker thread
    that carries out the tab's intents in order, and the render loop."""

    def __init__(self, live: LiveServer, client: viser.ClientHandle, session: Session):
        self.live, self.client, self.session = live, client, session
        self.scene = client.scene
        self.closed = False
        self.api_token: str | None = None  # AUV_API_TOKEN once this tab gave it
        self.frames_sent = 0
        self.ticks: deque[tuple[float, float]] = deque(maxlen=200)  # (wall, cpu) ms
        self.tick_count = 0
        self._wake = threading.Event()  # the render loop's sleep, cut short by a change
        self.state = ViewState()
        self.state.listener = self._wake.set
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._frame, self._frame_t = session.frame(), time.perf_counter()
        self.notices = Notices(self)
        self.editor = MapEditor(self)
        self.files = WorldFiles(self)
        self.camera = Camera(self)
        # The page gets the panel and the map whole, their handlers attached: sent widget
        # by widget, Play showed before its handler was wired and a quick click was lost.
        with client.atomic():
            self.panel = Panel(self, self._frame)
            self.view3d = View3D(self)  # a 3D world's layers, camera and folder
            self.is_3d = self._frame.scenario.is_3d
            self.layers = self.view3d.layers() if self.is_3d else self._layers_2d()
            self._use_3d(self.is_3d)
            ed = self.editor

            @self.scene.on_click()
            async def _(e: viser.SceneClickEvent) -> None:
                sc = self.scenario  # a 3D world's clicks land on its surface
                xy = _ground(e.ray_origin, e.ray_direction,
                             sc.map.depth.top if sc.is_3d else 0.0)
                if xy is not None:
                    self.submit(lambda: ed.click(*xy))

        # presenter mode as the page's address asks (its websocket's query: presenter.py)
        request = handshake(live.server, client.client_id) if live.server else None
        self.panel.presenter.start(presenter_options(getattr(request, "path", None)))
        self.camera.set()
        self._worker = threading.Thread(target=self._work, name="view-worker", daemon=True)
        self._worker.start()
        self._render = threading.Thread(target=self._render_loop, name="view-render",
                                        daemon=True)
        self._render.start()

    def _layers_2d(self) -> list:
        ed = self.editor
        self.field_layer = FieldLayer(self.scene, self.state, ed.ground_drag,
                                      self.panel.legend, period=self.live.budget.field_period)
        self.cand_layer = CandidatesLayer(self.scene, self.state)
        self.probe_layer = ProbeLayer(self.scene, self.state, self.panel.probe_text)
        return [
            self.field_layer,
            WorldLayer(self.scene, self.state, ed.obstacle_drag, ed.marker_drag),
            RunsLayer(self.scene, self.state),
            SonarLayer(self.scene, self.state),
            self.cand_layer,
            self.probe_layer,
            *beyond_layers(self.scene, self.panel.beyond),
        ]

    def _use_3d(self, on: bool) -> None:
        self.camera.orbit = self.view3d if on else None
        self.view3d.show(on)

    def _switch(self, is_3d: bool) -> None:
        """A world of the other kind was loaded: the scene starts over with its layers."""
        self.scene.reset()
        self.is_3d = is_3d
        self.layers = self.view3d.layers() if is_3d else self._layers_2d()
        self._use_3d(is_3d)
        self.camera.set()

    # -- plumbing -------------------------------------------------------------------------
    def close(self) -> None:
        self.closed = True
        self._jobs.put(None)
        self._wake.set()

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
    def last_frame(self) -> Frame:
        """The last snapshot taken (no new read of the session)."""
        return self._frame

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
                self.notices.notify("Edit refused", "; ".join(
                    self.notices.name_obstacles(e) for e in exc.errors), "red")
            except ParamError as exc:
                self.notices.notify("Parameter refused", str(exc), "red")
            except Exception as exc:  # show it rather than lose the tab's worker
                self.notices.notify("Error", f"{type(exc).__name__}: {exc}", "red")

    # -- the render loop ------------------------------------------------------------------
    def _render_loop(self) -> None:
        tick, plot_time, panel_time = 0, 0.0, 0.0
        while not self.closed:
            t0, c0 = time.perf_counter(), time.thread_time()
            s = self.session
            if s.closed:
                self.panel.status_md.content = "**This session has ended (idle). Reload the page.**"
                return
            try:
                prev = self._frame
                if prev.scenario.is_3d != self.is_3d:
                    self._switch(prev.scenario.is_3d)
                if self.is_3d:  # the 3D view: the barrier only, no rollouts
                    fr = self.frame(field=self.view3d.wants_field(prev), arrival=False,
                                    wait=LOCK_WAIT_S)
                else:
                    probe = self.probe_layer
                    fr = self.frame(field=self.field_layer.wants_field(prev)
                                    or probe.wants_field(prev),
                                    arrival=self.field_layer.wants_arrival(prev)
                                    or probe.wants_arrival(),
                                    candidates=self.cand_layer.wants_candidates(prev),
                                    wait=LOCK_WAIT_S)
                with self.client.atomic():
                    sent = [layer.update(fr) for layer in self.layers]
                    self.camera.track()  # the vehicle followed, a zoom, a focus
                    self.notices.update(fr.run_version)  # a run's end goes on Reset
                    if t0 - panel_time >= PANEL_PERIOD_S:
                        panel_time = t0
                        plot = t0 - plot_time >= PLOT_PERIOD_S
                        plot_time = t0 if plot else plot_time
                        self.panel.update(fr, plot)
                        if self.is_3d:
                            self.view3d.sync(fr)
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
            period = self.live.budget.period()  # shared by the tabs: live/pacing.py
            self._wake.wait(max(0.0, period - (time.perf_counter() - t0)))  # or a choice
            self._wake.clear()


def _ground(origin, direction, z0: float = 0.0) -> tuple[float, float] | None:
    oz, dz = origin[2] - z0, direction[2]
    if abs(dz) < 1e-9:
        return None
    t = -oz / dz
    return (origin[0] + t * direction[0], origin[1] + t * direction[1])
