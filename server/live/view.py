"""The viser live view and editor: one `ClientView` per browser tab, each on its own
`Session`.

Threads: viser calls our `async` callbacks on its event loop; they only record what the
user did and queue the work, which one worker thread per tab carries out in order (so
a slow edit never blocks viser's loop and drag phases never overtake each other). One
render thread per tab reads the session ~25 times a second and pushes what changed; the
field image, the trail, the plot and the readouts are sent at lower rates.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from planner.geometry import obstacle_geometry
from planner.planners.base import ParamError, available
from planner.scenario import ScenarioError, bundled_names
from server.live import render
from server.session import Session, SessionLimitError, SessionManager

TOOLS = ("Select / drag", "Polygon", "Circle", "Brush", "Eraser")
SPEEDS = {"0.25x": 0.25, "0.5x": 0.5, "1x (real time)": 1.0, "2x": 2.0, "5x": 5.0,
          "10x": 10.0, "max": math.inf}
FIELDS = ("barrier h", "arrival time t_c", "none")
PARAMS = ("gamma", "alpha_clip", "horizon", "u_max", "r_max")
Z_OBST, Z_LINE, Z_MARK, Z_VEH = 0.02, 0.05, 0.08, 0.12


class LiveServer:
    """The viser server, the session manager and one view per connected tab."""

    def __init__(self, manager: SessionManager, host: str = "127.0.0.1", port: int = 8080,
                 fps: float = 25.0, rest_url: str | None = None):
        self.manager = manager
        self.host, self.requested_port = host, port
        self.fps = fps
        self.rest_url = rest_url
        self.server: viser.ViserServer | None = None
        self.views: dict[int, ClientView] = {}

    @property
    def port(self) -> int:
        return self.server.get_port() if self.server else self.requested_port

    def start(self) -> None:
        srv = viser.ViserServer(host=self.host, port=self.requested_port,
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
            try:
                session = self.manager.create()
            except SessionLimitError as exc:
                client.gui.add_markdown(f"**The sandbox is full.** {exc}")
                return
            self.views[client.client_id] = ClientView(self, client, session)

        @srv.on_client_disconnect
        def _disconnect(client: viser.ClientHandle) -> None:
            view = self.views.pop(client.client_id, None)
            if view is not None:
                view.close()
                self.manager.close(view.session.id)

    def stop(self) -> None:
        for view in list(self.views.values()):
            view.close()
        self.views.clear()
        if self.server is not None:
            self.server.stop()
            self.server = None

    def frames_sent(self) -> int:
        return sum(v.frames_sent for v in self.views.values())


class ClientView:
    """The map, the editor and the panel of one browser tab, on one session."""

    def __init__(self, live: LiveServer, client: viser.ClientHandle, session: Session):
        self.live, self.client, self.session = live, client, session
        self.scene, self.gui = client.scene, client.gui
        self.closed = False
        self.frames_sent = 0
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._lock = threading.RLock()
        self.tool = TOOLS[0]
        self.selected: int | None = None
        self.draft: list[tuple[float, float]] = []  # polygon vertices / circle centre
        self.stroke: list[tuple[float, float]] = []  # brush stroke in progress
        self.field_kind = FIELDS[0]
        self.show_candidates = False
        self._drawn_world = -1
        self._drawn_runs = -1
        self._obst: dict[int, Any] = {}
        self._movers: dict[int, tuple[Any, tuple[float, float]]] = {}
        self._runs: list[dict[str, Any]] = []
        self._drag: dict[str, Any] = {}
        self._field_key: tuple | None = None
        self._field_time = 0.0
        self._seen: np.ndarray | None = None
        self._seen_upto = 0
        self._last_message = ""
        self._cand_key: tuple | None = None
        self._camera_updates = 0
        session.subscribe(self._on_session_event)
        self._build_gui()
        self._build_scene()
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

    def _work(self) -> None:
        while True:
            fn = self._jobs.get()
            if fn is None or self.closed:
                return
            try:
                fn()
            except ScenarioError as exc:
                self.notify("Edit refused", "; ".join(exc.errors), "red")
            except ParamError as exc:
                self.notify("Parameter refused", str(exc), "red")
            except Exception as exc:  # show it rather than lose the tab's worker
                self.notify("Error", f"{type(exc).__name__}: {exc}", "red")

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
        self.notify(title, self.session.message, colour, auto_close=None)

    # -- GUI --------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, s = self.gui, self.session
        self.status_md = gui.add_markdown(self._status_text())
        tabs = gui.add_tab_group()

        # World tab: the editor
        with tabs.add_tab("World", icon=viser.Icon.PENCIL):
            self.tool_dd = gui.add_dropdown("Tool", TOOLS, initial_value=self.tool)
            self.tool_hint = gui.add_markdown(self._tool_hint())
            with gui.add_folder("Drawing"):
                self.close_btn = gui.add_button("Close polygon", icon=viser.Icon.POLYGON)
                self.cancel_btn = gui.add_button("Cancel drawing", color="gray")
                self.brush_slider = gui.add_slider("Brush radius (m)", 0.5, 10.0, 0.5, 2.0)
            with gui.add_folder("Selected obstacle"):
                self.sel_md = gui.add_markdown("Nothing selected: pick the Select tool and "
                                               "click an obstacle.")
                self.vel_in = gui.add_vector2("Velocity (m/s)", (0.0, 0.0), step=0.05)
                self.vel_btn = gui.add_button("Set velocity", icon=viser.Icon.ARROW_RIGHT)
                self.del_btn = gui.add_button("Delete obstacle", color="red",
                                              icon=viser.Icon.TRASH)
            with gui.add_folder("Start and goal"):
                self.heading_slider = gui.add_slider(
                    "Start heading (deg)", -180.0, 180.0, 1.0,
                    round(math.degrees(s.scenario.start.heading), 1))
                self.tol_in = gui.add_number("Goal tolerance (m)", s.scenario.goal.tolerance,
                                             min=0.1, max=20.0, step=0.1)
            with gui.add_folder("World file"):
                self.undo_btn = gui.add_button("Undo last edit", icon=viser.Icon.ARROW_BACK_UP)
                self.bundled_dd = gui.add_dropdown("Bundled scenario", bundled_names(),
                                                   initial_value=self._bundled_default())
                self.load_btn = gui.add_button("Load bundled", icon=viser.Icon.FOLDER_OPEN)
                self.new_btn = gui.add_button("New empty world", icon=viser.Icon.FILE_PLUS)
                self.upload_btn = gui.add_upload_button("Upload scenario file",
                                                        icon=viser.Icon.UPLOAD,
                                                        mime_type=".json,.yaml,.yml,"
                                                        "application/json")
                self.save_btn = gui.add_button("Save / download", icon=viser.Icon.DOWNLOAD)
                self.rest_btn = gui.add_button("Send to REST API as batch job",
                                               icon=viser.Icon.SEND,
                                               disabled=self.live.rest_url is None)
                self.rest_md = gui.add_markdown("")

        # Run tab
        with tabs.add_tab("Run", icon=viser.Icon.PLAYER_PLAY):
            self.play_btns = gui.add_button_group("Run", ("Play", "Pause", "Step", "Reset"))
            self.speed_dd = gui.add_dropdown("Speed", tuple(SPEEDS),
                                             initial_value="1x (real time)")
            self.planner_dd = gui.add_dropdown("Planner", tuple(available()),
                                               initial_value=s.planner)
            self.param_in: dict[str, Any] = {}
            with gui.add_folder("Parameters (next step)"):
                defaults = self._param_values()
                specs = {"gamma": (0.001, 1.0, 0.005), "alpha_clip": (0.01, 1.0, 0.01),
                         "horizon": (1, 200, 1), "u_max": (0.1, 10.0, 0.1),
                         "r_max": (0.05, 3.0, 0.05)}
                for name in PARAMS:
                    lo, hi, step = specs[name]
                    self.param_in[name] = gui.add_number(name, defaults.get(name, lo),
                                                         min=lo, max=hi, step=step)
                self.sonar_in = gui.add_number("sonar range (m)",
                                               s.scenario.sensing.sonar_range,
                                               min=1.0, max=500.0, step=1.0)
                self.sensing_dd = gui.add_dropdown("Sensing", ("local", "global"),
                                                   initial_value=s.scenario.sensing.mode)
            self.readout_md = gui.add_markdown(self._readout_text())
            self.plot = gui.add_uplot(
                (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
                ({"label": "t (s)"},
                 {"label": "speed (m/s)", "stroke": "#d03030", "width": 2},
                 {"label": "h", "stroke": "#2a7ab0", "width": 2},
                 {"label": "clearance (m)", "stroke": "#2e9a4a", "width": 2, "scale": "m"}),
                scales={"x": {"time": False}, "y": {"auto": True}, "m": {"auto": True}},
                axes=({}, {"scale": "y"}, {"scale": "m", "side": 1, "grid": {"show": False}}),
                title="speed, h and clearance", aspect=1.6)
            with gui.add_folder("Inside one step"):
                self.cand_cb = gui.add_checkbox("Show candidate rollouts", False,
                                                hint="At a paused step: every (u, r) the "
                                                "MPC weighed, coloured by the barrier test")
                self.cand_md = gui.add_markdown("Pause (or Step), then tick the box.")

        # View tab
        with tabs.add_tab("View", icon=viser.Icon.EYE):
            self.field_dd = gui.add_dropdown("Field layer", FIELDS, initial_value=FIELDS[0])
            self.legend_img = gui.add_image(render.colour_bar(), label="colour map",
                                            format="png")
            self.legend_md = gui.add_markdown("")
            self.pred_cb = gui.add_checkbox("Predicted horizon", True)
            self.sonar_cb = gui.add_checkbox("Sonar disk", True)
            self.trail_cb = gui.add_checkbox("Trail", True)
            gui.add_markdown(
                "**Map key.** Orange cells: obstacles the sonar has found. Dark cells: "
                "obstacles not yet seen. Dimmed water: not yet seen. Grey shapes: true "
                "obstacle outlines; blue arrows and ghosts: moving obstacles' velocity and "
                "positions over the horizon. Green disc: start (drag it; drag the small knob "
                "to turn the heading). Red ring: goal (drag it).")

        # Compare tab
        with tabs.add_tab("Compare", icon=viser.Icon.CHART_LINE):
            gui.add_markdown("Run more planners on the same world at once; each path has "
                             "its own colour.")
            self.cmp_cb = {p: gui.add_checkbox(p, False) for p in available()}
            self.cmp_btn = gui.add_button("Apply (restarts the runs)",
                                          icon=viser.Icon.ARROWS_SPLIT)
            self.cmp_md = gui.add_markdown("")

        self._wire_gui()

    def _bundled_default(self) -> str:
        names = bundled_names()
        return self.session.scenario.name if self.session.scenario.name in names else names[0]

    def _param_values(self) -> dict[str, Any]:
        p = getattr(self.session.main.sim.planner, "params", None)
        return {k: getattr(p, k) for k in PARAMS if p is not None and hasattr(p, k)}

    def _tool_hint(self) -> str:
        return {
            "Select / drag": "Click an obstacle to select it; drag it to move it. Drag the "
                             "start, its heading knob or the goal.",
            "Polygon": "Click the vertices in order; click the first vertex again or press "
                       "*Close polygon*.",
            "Circle": "Click the centre, then click a point on the rim.",
            "Brush": "Drag on the map to paint grid obstacles.",
            "Eraser": "Drag on the map to erase painted (grid) obstacles.",
        }[self.tool]

    def _wire_gui(self) -> None:
        s = self.session
        sub = self.submit

        @self.tool_dd.on_update
        async def _(_e) -> None:
            self.tool = self.tool_dd.value
            self.tool_hint.content = self._tool_hint()
            self.draft = []
            sub(self._draw_draft)

        @self.close_btn.on_click
        async def _(_e) -> None:
            sub(self._close_polygon)

        @self.cancel_btn.on_click
        async def _(_e) -> None:
            self.draft = []
            sub(self._draw_draft)

        @self.vel_btn.on_click
        async def _(_e) -> None:
            idx, (vx, vy) = self.selected, self.vel_in.value
            if idx is not None:
                sub(lambda: s.set_velocity(idx, vx, vy))

        @self.del_btn.on_click
        async def _(_e) -> None:
            idx = self.selected
            if idx is not None:
                self.selected = None
                sub(lambda: (s.remove_obstacle(idx), self._show_selection()))

        @self.heading_slider.on_update
        async def _(_e) -> None:
            h = math.radians(self.heading_slider.value)
            if abs(h - s.scenario.start.heading) > 1e-3:
                sub(lambda: s.set_start(s.scenario.start.x, s.scenario.start.y, h))

        @self.tol_in.on_update
        async def _(_e) -> None:
            tol = float(self.tol_in.value)
            if abs(tol - s.scenario.goal.tolerance) > 1e-9:
                sub(lambda: s.set_goal(s.scenario.goal.x, s.scenario.goal.y, tol))

        @self.undo_btn.on_click
        async def _(_e) -> None:
            sub(lambda: s.undo() or self.notify("Undo", "Nothing to undo."))

        @self.load_btn.on_click
        async def _(_e) -> None:
            name = self.bundled_dd.value
            sub(lambda: (s.load_bundled(name), self._after_load()))

        @self.new_btn.on_click
        async def _(_e) -> None:
            sub(lambda: (s.new_world(), self._after_load()))

        @self.upload_btn.on_upload
        async def _(_e) -> None:
            f = self.upload_btn.value
            sub(lambda: self._upload(f.name, f.content))

        @self.save_btn.on_click
        async def _(_e) -> None:
            sub(self._download)

        @self.rest_btn.on_click
        async def _(_e) -> None:
            sub(self._send_to_rest)

        @self.play_btns.on_click
        async def _(_e) -> None:
            v = self.play_btns.value
            act = {"Play": s.play, "Pause": s.pause, "Step": s.step_once,
                   "Reset": s.reset}[v]
            sub(act)

        @self.speed_dd.on_update
        async def _(_e) -> None:
            sp = SPEEDS[self.speed_dd.value]
            sub(lambda: s.set_speed(sp))

        @self.planner_dd.on_update
        async def _(_e) -> None:
            name = self.planner_dd.value
            if name != s.planner:
                sub(lambda: (s.set_planner(name), self._sync_param_inputs()))

        for name, handle in self.param_in.items():
            def make(name=name, handle=handle):
                async def cb(_e) -> None:
                    value = handle.value
                    if name == "horizon":
                        value = int(value)
                    if self._param_values().get(name) == value:
                        return

                    def apply() -> None:
                        try:
                            s.set_params({name: value})
                        except ParamError:
                            self._sync_param_inputs()
                            raise
                    sub(apply)
                return cb
            handle.on_update(make())

        @self.sonar_in.on_update
        async def _(_e) -> None:
            r = float(self.sonar_in.value)
            if abs(r - s.scenario.sensing.sonar_range) > 1e-9:
                sub(lambda: s.set_sensing(sonar_range=r))

        @self.sensing_dd.on_update
        async def _(_e) -> None:
            mode = self.sensing_dd.value
            if mode != s.scenario.sensing.mode:
                sub(lambda: s.set_sensing(mode=mode))

        @self.field_dd.on_update
        async def _(_e) -> None:
            self.field_kind = self.field_dd.value
            self._field_key = None

        @self.cand_cb.on_update
        async def _(_e) -> None:
            self.show_candidates = self.cand_cb.value
            self._cand_key = None
            if self.show_candidates:
                sub(s.pause)
            sub(self._set_camera)

        for cb in (self.pred_cb, self.sonar_cb, self.trail_cb):
            cb.on_update(self._visibility_changed)

        @self.cmp_btn.on_click
        async def _(_e) -> None:
            names = [p for p, c in self.cmp_cb.items() if c.value and p != s.planner]
            sub(lambda: s.set_compare(names))

    async def _visibility_changed(self, _e) -> None:
        for run in self._runs:
            run["pred"].visible = self.pred_cb.value
            run["trail"].visible = self.trail_cb.value
        self.sonar.visible = self.sonar_cb.value

    def _sync_param_inputs(self) -> None:
        vals = self._param_values()
        for name, handle in self.param_in.items():
            handle.disabled = name not in vals
            if name in vals and handle.value != vals[name]:
                handle.value = vals[name]
        if self.planner_dd.value != self.session.planner:
            self.planner_dd.value = self.session.planner

    def _after_load(self) -> None:
        s = self.session.scenario
        self.selected = None
        self.draft = []
        self._show_selection()
        self._sync_param_inputs()
        self.heading_slider.value = round(math.degrees(s.start.heading), 1)
        self.tol_in.value = s.goal.tolerance
        self.sonar_in.value = s.sensing.sonar_range
        self.sensing_dd.value = s.sensing.mode
        self._set_camera()

    def _upload(self, name: str, content: bytes) -> None:
        try:
            sc = self.session.load_text(content)
        except ScenarioError as exc:
            reasons = "\n".join(f"- `{e}`" for e in exc.errors[:12])
            self.notify(f"Upload refused: {name}",
                        f"The file is not a valid scenario; the current world is kept.\n"
                        f"{reasons}", "red", auto_close=None)
            self.rest_md.content = f"**Upload refused ({name}):**\n{reasons}"
            return
        self._after_load()
        self.notify("Loaded", f"{name}: {sc.name}", "green")

    def _download(self) -> None:
        text = self.session.dumps()
        name = self.session.scenario.name or "scenario"
        self.client.send_file_download(f"{name}.json", text.encode("utf-8"),
                                       save_immediately=True)

    def _send_to_rest(self) -> None:
        import httpx

        body = self.session.job_request()
        try:
            resp = httpx.post(f"{self.live.rest_url}/api/jobs", json=body, timeout=10.0)
        except httpx.HTTPError as exc:
            self.rest_md.content = f"The REST API did not answer: {exc}"
            return
        if resp.status_code in (200, 201, 202):
            job = resp.json()
            jid = job.get("id") or job.get("job_id")
            url = f"{self.live.rest_url}/api/jobs/{jid}"
            self.rest_md.content = f"Job **{jid}** queued: [{url}]({url})"
        else:
            self.rest_md.content = (f"The REST API refused the job ({resp.status_code}): "
                                    f"{resp.text[:300]}")

    def _status_text(self) -> str:
        s = self.session
        if s.message:
            msg = s.message
        elif s.playing:
            msg = "Running."
        elif s.main.sim.k > 0:
            msg = f"Paused at t = {s.main.sim.t:.1f} s: Play or Step to go on, Reset to restart."
        else:
            msg = "Paused. Draw, then press Play."
        return f"**{s.scenario.name}** · session `{s.id}` · {msg}"

    def _readout_text(self) -> str:
        r = self.session.readouts()

        def f(v, fmt=".2f"):
            return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
                else format(v, fmt)
        fb = f" · fallback **{r['fallback']}**" if r["fallback"] else ""
        return (f"| | |\n|---|---|\n| time | {f(r['t'], '.1f')} s |\n"
                f"| speed | {f(r['speed'])} m/s |\n"
                f"| distance to goal | {f(r['distance_to_goal'], '.1f')} m |\n"
                f"| h at vehicle | {f(r['h'], '.3f')} |\n"
                f"| min clearance | {f(r['min_clearance'])} m |\n"
                f"| solver | {r['solver_status']}{fb} |\n"
                f"| step time | {f(r['step_ms'])} ms |\n"
                f"| infeasible steps | {r['infeasible_steps']} |\n"
                f"| status | **{r['status']}** ({r['planner']}) |")

    # -- scene ------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        sc = self.scene

        @sc.on_click()
        async def _(e: viser.SceneClickEvent) -> None:
            xy = self._ground(e.ray_origin, e.ray_direction)
            if xy is not None:
                self.submit(lambda: self._click(*xy))

        @self.client.camera.on_update
        async def _(cam) -> None:
            self._camera_updates += 1
            if self._camera_updates > 3 and self._camera_off(cam):
                self._set_camera()

        self._draw_world()
        self._set_camera()

    def _camera_goal(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.session.scenario.map
        cx, cy = m.width / 2, m.height / 2
        fov = math.radians(16)
        span = max(m.height, m.width / 1.25) * 1.06
        if self.show_candidates:  # the inside-one-step view zooms onto the vehicle
            st = self.session.main.sim.state
            p = getattr(self.session.main.sim.planner, "params", None)
            reach = getattr(p, "horizon", 20) * getattr(p, "dt", 0.1) * getattr(p, "u_max", 2)
            cx, cy, span = st.x, st.y, max(3.0 * reach, 8.0)
        dist = span / (2 * math.tan(fov / 2))
        return np.array([cx, cy - 0.1, dist]), np.array([cx, cy, 0.0])

    def _set_camera(self) -> None:
        pos, look = self._camera_goal()
        cam = self.client.camera
        with self.client.atomic():
            cam.fov = math.radians(16)
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(pos)
            cam.look_at = tuple(look)

    def _camera_off(self, cam) -> bool:
        pos, look = self._camera_goal()
        return (np.linalg.norm(np.asarray(cam.position) - pos) > 0.02 * pos[2]
                or np.linalg.norm(np.asarray(cam.look_at) - look) > 0.02 * pos[2])

    @staticmethod
    def _ground(origin, direction) -> tuple[float, float] | None:
        oz, dz = origin[2], direction[2]
        if abs(dz) < 1e-9:
            return None
        t = -oz / dz
        return (origin[0] + t * direction[0], origin[1] + t * direction[1])

    def _draw_world(self) -> None:
        """(Re)draw everything that depends on the world: ground, obstacles, markers."""
        s = self.session
        with self._lock:
            sc = s.scenario
            version = s.world_version
            m = sc.map
            sc_scene = self.scene
            if getattr(self, "_map_key", None) != (m.width, m.height, m.resolution):
                self._map_key = (m.width, m.height, m.resolution)
                ny, nx = m.shape
                self.ground = sc_scene.add_image(
                    "/ground", np.zeros((ny, nx, 3), np.uint8), render_width=m.width,
                    render_height=m.height, position=(m.width / 2, m.height / 2, 0.0),
                    format="jpeg", jpeg_quality=90, cast_shadow=False, receive_shadow=False)
                self.ground.on_drag("left")(self._ground_drag)
                border = render.polyline_segments(
                    np.array([[0, 0], [m.width, 0], [m.width, m.height], [0, m.height],
                              [0, 0]]), Z_LINE)
                sc_scene.add_line_segments("/border", border, (40, 40, 40), thickness=2.0,
                                           thickness_units="screen")
                self._seen = None
                self._set_camera()
            for h in self._obst.values():
                h.remove()
            self._obst.clear()
            self._movers.clear()
            for i, o in enumerate(sc.obstacles):
                if o.kind == "raster":
                    continue  # drawn in the ground image, cell by cell
                geom = obstacle_geometry(o)
                v, f = render.triangulate(geom)
                if len(f) == 0:
                    continue
                v[:, 2] = Z_OBST
                moving = getattr(o, "moving", False)
                colour = (255, 200, 40) if i == self.selected else \
                    ((70, 110, 200) if moving else (90, 96, 110))
                h = sc_scene.add_mesh_simple(f"/obst/{i}", v, f, color=colour, opacity=0.55,
                                             cast_shadow=False, receive_shadow=False,
                                             side="double")
                sc_scene.add_line_segments(f"/obst/{i}/outline", render.outline_segments(
                    geom, Z_LINE), (30, 30, 40), thickness=1.5, thickness_units="screen")
                h.on_drag("left")(self._make_obstacle_drag(i))
                self._obst[i] = h
                if moving:
                    vx, vy = o.velocity
                    c = geom.centroid
                    horizon = self._horizon_s()
                    sc_scene.add_line_segments(
                        f"/obst/{i}/arrow", render.arrow_segments(c.x, c.y, vx * 5, vy * 5,
                                                                  Z_MARK),
                        (20, 60, 220), thickness=3.0, thickness_units="screen")
                    ghosts = [render.outline_segments(
                        shapely_translate(geom, vx * tt, vy * tt), Z_LINE)
                        for tt in np.linspace(horizon / 4, horizon, 4)]
                    sc_scene.add_line_segments(f"/obst/{i}/ghosts", np.concatenate(ghosts),
                                               (70, 110, 200), thickness=1.0,
                                               thickness_units="screen")
                    self._movers[i] = (h, (vx, vy))
            # start (drag), heading knob (drag), goal (drag)
            st, g = sc.start, sc.goal
            size = max(m.width, m.height) / 100.0
            v, f = render.disc_mesh(1.2 * size, z=Z_MARK)
            self.start_h = sc_scene.add_mesh_simple("/start", v, f, color=(30, 170, 60),
                                                    position=(st.x, st.y, 0.0),
                                                    cast_shadow=False, receive_shadow=False)
            self.start_h.on_drag("left")(self._marker_drag("start"))
            kx, ky = self._knob_xy(st.x, st.y, st.heading)
            sc_scene.add_line_segments(
                "/start_line", render.polyline_segments(np.array([[st.x, st.y], [kx, ky]]),
                                                        Z_MARK), (30, 140, 50), thickness=3.0,
                thickness_units="screen")
            v, f = render.disc_mesh(0.7 * size, z=Z_MARK)
            self.knob_h = sc_scene.add_mesh_simple("/start_knob", v, f, color=(20, 110, 40),
                                                   position=(kx, ky, 0.0), cast_shadow=False,
                                                   receive_shadow=False)
            self.knob_h.on_drag("left")(self._marker_drag("heading"))
            v, f = render.disc_mesh(max(g.tolerance, 1.2 * size), z=Z_MARK)
            self.goal_h = sc_scene.add_mesh_simple("/goal", v, f, color=(220, 40, 40),
                                                   opacity=0.8, position=(g.x, g.y, 0.0),
                                                   cast_shadow=False, receive_shadow=False)
            sc_scene.add_line_segments("/goal/ring", render.ring_segments(
                max(g.tolerance, 1.2 * size) * 1.6, z=Z_MARK), (160, 20, 20), thickness=2.0,
                thickness_units="screen")
            self.goal_h.on_drag("left")(self._marker_drag("goal"))
            self.sonar = sc_scene.add_line_segments(
                "/sonar", render.ring_segments(sc.sensing.sonar_range, z=Z_LINE),
                (255, 255, 255), thickness=2.0, thickness_units="screen",
                visible=self.sonar_cb.value)
            self._drawn_world = version
            self._field_key = None
            self._cand_key = None
            if self.heading_slider.value != round(math.degrees(st.heading), 1):
                self.heading_slider.value = round(math.degrees(st.heading), 1)

    def _horizon_s(self) -> float:
        p = getattr(self.session.main.sim.planner, "params", None)
        return float(getattr(p, "horizon", 20) * getattr(p, "dt", 0.1))

    def _knob_xy(self, x: float, y: float, heading: float) -> tuple[float, float]:
        m = self.session.scenario.map
        L = max(m.width, m.height) / 18.0
        return x + L * math.cos(heading), y + L * math.sin(heading)

    # -- editing ----------------------------------------------------------------------------
    def _click(self, x: float, y: float) -> None:
        s = self.session
        m = s.scenario.map
        if not (0 <= x <= m.width and 0 <= y <= m.height):
            return
        tool = self.tool
        if tool == "Select / drag":
            self.selected = self._hit(x, y)
            self._show_selection()
            self._drawn_world = -2  # recolour the selection
        elif tool == "Polygon":
            snap = 0.025 * max(m.width, m.height)
            if len(self.draft) >= 3 and math.dist(self.draft[0], (x, y)) < snap:
                self._close_polygon()
                return
            self.draft.append((x, y))
            self._draw_draft()
        elif tool == "Circle":
            if not self.draft:
                self.draft = [(x, y)]
                self._draw_draft()
            else:
                c = self.draft[0]
                self.draft = []
                self._draw_draft()
                r = math.dist(c, (x, y))
                if r > 0:
                    s.add_obstacle({"kind": "circle", "center": [c[0], c[1]], "radius": r})
        elif tool in ("Brush", "Eraser"):
            s.paint([(x, y)], float(self.brush_slider.value), erase=tool == "Eraser")

    def _close_polygon(self) -> None:
        pts = list(self.draft)
        self.draft = []
        self._draw_draft()
        why = render.simple_polygon(pts)
        if why is not None:
            self.notify("Polygon refused", why, "red")
            return
        self.session.add_obstacle({"kind": "polygon", "points": [list(p) for p in pts]})

    def _draw_draft(self) -> None:
        pts = np.asarray(self.draft, float).reshape(-1, 2)
        if self.tool == "Circle" and len(pts):
            r = 0.01 * self.session.scenario.map.width
            self.scene.add_line_segments("/draft", render.ring_segments(r, z=Z_MARK) +
                                         np.array([pts[0, 0], pts[0, 1], 0], np.float32),
                                         (255, 120, 0), thickness=3.0,
                                         thickness_units="screen")
        elif len(pts):
            self.scene.add_line_segments("/draft", render.polyline_segments(pts, Z_MARK),
                                         (255, 120, 0), thickness=3.0,
                                         thickness_units="screen")
            self.scene.add_point_cloud("/draft/pts", np.column_stack(
                [pts, np.full(len(pts), Z_MARK)]).astype(np.float32),
                colors=(255, 80, 0), point_size=0.012 * self.session.scenario.map.width,
                point_shape="circle")
        else:
            self.scene.add_line_segments("/draft", np.zeros((1, 2, 3), np.float32),
                                         (255, 120, 0), visible=False)

    def _hit(self, x: float, y: float) -> int | None:
        from shapely.geometry import Point

        s = self.session
        t = s.main.sim.t
        p = Point(x, y)
        tol = 0.01 * max(s.scenario.map.width, s.scenario.map.height)
        for i in range(len(s.scenario.obstacles) - 1, -1, -1):
            o = s.scenario.obstacles[i]
            if o.kind == "raster":
                continue
            if obstacle_geometry(o, t).distance(p) <= tol:
                return i
        return None

    def _show_selection(self) -> None:
        s = self.session
        i = self.selected
        if i is None or i >= len(s.scenario.obstacles):
            self.selected = None
            self.sel_md.content = "Nothing selected."
            return
        o = s.scenario.obstacles[i]
        desc = {"polygon": lambda: f"polygon, {len(o.points)} vertices",
                "circle": lambda: f"circle, r = {o.radius:.2f} m",
                "raster": lambda: "raster"}[o.kind]()
        self.sel_md.content = f"**obstacles[{i}]**: {desc}"
        vel = getattr(o, "velocity", None) or (0.0, 0.0)
        self.vel_in.value = (float(vel[0]), float(vel[1]))

    def _make_obstacle_drag(self, index: int):
        async def cb(e: viser.SceneNodeDragEvent) -> None:
            if self.tool != "Select / drag":
                return
            key = f"obst{index}"
            st = self._drag.get(key)
            if st is None:
                st = self._drag[key] = {"grab": e.start_position,
                                        "base": tuple(e.target.position)}
            dx = e.end_position[0] - st["grab"][0]
            dy = e.end_position[1] - st["grab"][1]
            bx, by, _ = st["base"]
            e.target.position = (bx + dx, by + dy, 0.0)
            if e.phase == "end":
                self._drag.pop(key, None)
                self.selected = index

                def commit() -> None:
                    self.session.move_obstacle(index, dx, dy)
                    self._show_selection()
                self.submit(commit)
        return cb

    def _marker_drag(self, which: str):
        async def cb(e: viser.SceneNodeDragEvent) -> None:
            x, y = e.end_position[0], e.end_position[1]
            m = self.session.scenario.map
            x, y = min(max(x, 0.0), m.width), min(max(y, 0.0), m.height)
            e.target.position = (x, y, 0.0)
            if e.phase != "end":
                return
            s = self.session
            if which == "start":
                self.submit(lambda: s.set_start(x, y))
            elif which == "goal":
                self.submit(lambda: s.set_goal(x, y))
            else:
                st = s.scenario.start
                heading = math.atan2(y - st.y, x - st.x)
                self.submit(lambda: s.set_start(st.x, st.y, heading))
            # a refused edit is redrawn where it was
            self.submit(lambda: setattr(self, "_drawn_world", -2))
        return cb

    async def _ground_drag(self, e: viser.SceneNodeDragEvent) -> None:
        if self.tool not in ("Brush", "Eraser"):
            return
        x, y = e.end_position[0], e.end_position[1]
        if e.phase == "start" or not self.stroke:
            self.stroke = [(e.start_position[0], e.start_position[1])]
        self.stroke.append((x, y))
        pts = np.asarray(self.stroke, np.float32)
        colour = (40, 40, 50) if self.tool == "Brush" else (255, 255, 255)
        self.scene.add_line_segments(
            "/stroke", render.polyline_segments(pts, Z_MARK), colour,
            thickness=2 * float(self.brush_slider.value), thickness_units="world")
        if e.phase == "end":
            stroke, self.stroke = self.stroke, []
            erase = self.tool == "Eraser"
            radius = float(self.brush_slider.value)
            dense = _densify(stroke, radius / 2)

            def commit() -> None:
                try:
                    self.session.paint(dense, radius, erase=erase)
                finally:
                    self.scene.add_line_segments("/stroke", np.zeros((1, 2, 3), np.float32),
                                                 (0, 0, 0), visible=False)
            self.submit(commit)

    # -- the render loop --------------------------------------------------------------------
    def _render_loop(self) -> None:
        period = 1.0 / self.live.fps
        tick = 0
        last_steps = -1
        last_trail: list[int] = []
        while not self.closed:
            t0 = time.perf_counter()
            s = self.session
            if s.closed:
                self.status_md.content = "**This session has ended (idle). Reload the page.**"
                return
            try:
                fr = s.frame()
                sent = False
                with self.client.atomic():
                    if fr["world_version"] != self._drawn_world:
                        self._draw_world()
                        self._show_selection()
                        sent = True
                    if fr["run_version"] != self._drawn_runs:
                        self._build_runs(fr)
                        last_trail = [-1] * len(fr["runs"])
                        last_steps = -1
                        sent = True
                    # while playing, poses between planner steps are extrapolated along
                    # the heading (display only), so motion is smooth at real time
                    if fr["steps"] != last_steps or (fr["playing"] and
                                                     math.isfinite(fr["speed"])):
                        self._update_runs(fr)
                        sent = True
                    if tick % 5 == 0 and self.trail_cb.value:
                        for j, r in enumerate(fr["runs"]):
                            if r["trail_len"] != last_trail[j]:
                                last_trail[j] = r["trail_len"]
                                self._runs[j]["trail"].points = render.polyline_segments(
                                    s.trail(j), Z_LINE)
                                sent = True
                    if self._update_ground(fr):
                        sent = True
                    if tick % 4 == 0:
                        self._update_panel(fr, plot=tick % 12 == 0)
                    self._update_candidates(fr)
                last_steps = fr["steps"]
                if sent:
                    self.frames_sent += 1
            except Exception as exc:  # keep rendering; a broken frame must not kill the tab
                if self.closed or s.closed:
                    return
                self.status_md.content = f"Render error: {type(exc).__name__}: {exc}"
                time.sleep(0.5)
            tick += 1
            time.sleep(max(0.0, period - (time.perf_counter() - t0)))

    def _build_runs(self, fr: dict[str, Any]) -> None:
        for run in self._runs:
            for h in run.values():
                h.remove()
        self._runs = []
        m = self.session.scenario.map
        size = max(m.width, m.height) / 100.0
        for j, r in enumerate(fr["runs"]):
            col = render.RUN_COLOURS[j % len(render.RUN_COLOURS)]
            v, f = render.vehicle_mesh(3.0 * size, z=Z_VEH)
            veh = self.scene.add_mesh_simple(f"/run{j}/vehicle", v, f, color=col,
                                             position=(r["x"], r["y"], 0.0),
                                             wxyz=render.yaw_wxyz(r["heading"]),
                                             cast_shadow=False, receive_shadow=False)
            trail = self.scene.add_line_segments(
                f"/run{j}/trail", render.polyline_segments(np.array([[r["x"], r["y"]]]),
                                                            Z_LINE), col, thickness=2.5,
                thickness_units="screen", visible=self.trail_cb.value)
            pred = self.scene.add_line_segments(
                f"/run{j}/pred", render.polyline_segments(np.array([[r["x"], r["y"]]]),
                                                           Z_MARK), (255, 0, 255) if j == 0
                else col, thickness=4.0, thickness_units="screen",
                visible=self.pred_cb.value)
            label = self.scene.add_label(f"/run{j}/vehicle/label", r["planner"],
                                         position=(0.0, 2.5 * size, 0.0),
                                         visible=len(fr["runs"]) > 1)
            self._runs.append({"veh": veh, "trail": trail, "pred": pred, "label": label})
        self._drawn_runs = fr["run_version"]
        self._seen = None

    def _update_runs(self, fr: dict[str, Any]) -> None:
        ahead = 0.0
        if fr["playing"] and math.isfinite(fr["speed"]):
            ahead = min(fr["since_step"] * fr["speed"], fr["planner_dt"])
        for j, r in enumerate(fr["runs"]):
            if j >= len(self._runs):
                break
            h = self._runs[j]
            d = ahead * r["u"] if r["status"] == "running" else 0.0
            h["veh"].position = (r["x"] + d * math.cos(r["heading"]),
                                 r["y"] + d * math.sin(r["heading"]), 0.0)
            h["veh"].wxyz = render.yaw_wxyz(r["heading"])
            if r["predicted"] is not None:
                h["pred"].points = render.polyline_segments(r["predicted"], Z_MARK)
        main = fr["runs"][0]
        d = ahead * main["u"] if main["status"] == "running" else 0.0
        self.sonar.position = (main["x"] + d * math.cos(main["heading"]),
                               main["y"] + d * math.sin(main["heading"]), 0.0)
        t = fr["t"] + (ahead if main["status"] == "running" else 0.0)
        for handle, (vx, vy) in self._movers.values():
            handle.position = (vx * t, vy * t, 0.0)

    def _update_ground(self, fr: dict[str, Any]) -> bool:
        """Recompute the ground image when the field, the known cells or the seen area
        changed, at most ~5 times a second."""
        s = self.session
        sc = s.scenario
        local = sc.sensing.mode == "local"
        kind = self.field_kind
        moving = bool(self._movers)
        key = (kind, fr["world_version"], fr["run_version"], s.known_version(),
               fr["steps"] if (moving and kind == "barrier h") or local else 0)
        now = time.perf_counter()
        if key == self._field_key or (self._field_key is not None and
                                      now - self._field_time < 0.2):
            return False
        self._field_key, self._field_time = key, now
        snap = s.field(0)
        occ = s.main.sim.world.raster.occ
        seen = self._update_seen(fr) if local else None
        known = snap.known if local else None
        if kind == "barrier h":
            vals = snap.barrier
        elif kind == "arrival time t_c":
            vals = snap.arrival_time
        else:
            vals = None
        vr = render.field_range("h" if kind == "barrier h" else "t_c", vals) \
            if vals is not None else None
        self.ground.image = render.ground_image(occ, known, seen, vals, vr)
        if vals is None:
            self.legend_md.content = "No field layer: plain water."
            self.legend_img.visible = False
        else:
            self.legend_img.visible = True
            unit = "" if kind == "barrier h" else " m (arrival distance, as the paper's t_c)"
            self.legend_md.content = (
                f"**{kind}**: {vr[0]:.2f} (left, dark) to {vr[1]:.2f} (right, yellow){unit}. "
                + ("h is 0 on obstacles and grows to 1 beyond the clip distance."
                   if kind == "barrier h" else "Low near the goal."))
        return True

    def _update_seen(self, fr: dict[str, Any]) -> np.ndarray:
        s = self.session
        sc = s.scenario
        shape = sc.map.shape
        if self._seen is None or self._seen.shape != shape:
            self._seen = np.zeros(shape, bool)
            self._seen_upto = 0
        xy = s.trail(0, max_points=10**9)
        rng, res = sc.sensing.sonar_range, sc.map.resolution
        last = None
        for px, py in xy[max(0, self._seen_upto - 1):]:
            if last is None or math.dist(last, (px, py)) > 0.1 * rng:
                render.disk_mask(shape, res, px, py, rng, self._seen)
                last = (px, py)
        if len(xy):
            render.disk_mask(shape, res, xy[-1][0], xy[-1][1], rng, self._seen)
        self._seen_upto = len(xy)
        return self._seen

    def _update_panel(self, fr: dict[str, Any], plot: bool) -> None:
        s = self.session
        status = self._status_text()
        if status != self.status_md.content:
            self.status_md.content = status
        text = self._readout_text()
        if text != self.readout_md.content:
            self.readout_md.content = text
        if plot:
            t, sp, h, cl = (np.asarray(a, float) for a in s.history(0))
            if len(t) >= 2:
                self.plot.data = (t, sp, h, cl)
            if len(fr["runs"]) > 1 or self.cmp_md.content:
                self.cmp_md.content = _metrics_markdown(s.metrics_table())

    def _update_candidates(self, fr: dict[str, Any]) -> None:
        want = self.show_candidates and not fr["playing"]
        key = (fr["steps"], fr["world_version"], fr["run_version"]) if want else None
        if key == self._cand_key:
            return
        self._cand_key = key
        if not want:
            self.scene.add_line_segments("/cands", np.zeros((1, 2, 3), np.float32),
                                         (0, 0, 0), visible=False)
            if self.show_candidates:
                self.cand_md.content = "Pause to see the candidates of one step."
            return
        try:
            c = self.session.peek_candidates(0)
        except ParamError as exc:
            self.cand_md.content = str(exc)
            return
        X, Y = c["x"], c["y"]
        if X.size == 0:
            self.cand_md.content = "This planner returned no candidates."
            return
        segs, cols = [], []
        ok, nr = c["cbf_ok"], c["no_reversing_ok"]
        for k in range(len(X)):
            s = render.polyline_segments(np.column_stack([X[k], Y[k]]), Z_LINE)
            col = (40, 200, 60) if ok[k] and nr[k] else \
                ((250, 180, 0) if ok[k] else (230, 30, 30))
            segs.append(s)
            cols.append(np.tile(np.array(col, np.uint8), (len(s), 2, 1)))
        self.scene.add_line_segments("/cands", np.concatenate(segs), np.concatenate(cols),
                                     thickness=1.5, thickness_units="screen")
        k = c["chosen"]
        if k is not None:
            self.scene.add_line_segments(
                "/cands/chosen", render.polyline_segments(np.column_stack([X[k], Y[k]]),
                                                          Z_MARK), (255, 255, 255),
                thickness=5.0, thickness_units="screen")
        n = len(X)
        self.cand_md.content = (
            f"Step at t = {c['t']:.1f} s: **{n}** candidate (u, r) rollouts. "
            f"<span style='color:#28c83c'>**{int((ok & nr).sum())}**</span> meet the "
            f"barrier and no-reversing constraints, "
            f"<span style='color:#e0a000'>**{int((ok & ~nr).sum())}**</span> meet only the "
            f"barrier, <span style='color:#e61e1e'>**{int((~ok).sum())}**</span> violate "
            f"the barrier h(x+) >= (1 - gamma) h(x). White: the chosen one "
            f"(u = {c['u_cmd']:.2f} m/s, r = {c['r_cmd']:.3f} rad/s).")


def _densify(points: list[tuple[float, float]], step: float) -> list[tuple[float, float]]:
    """Points along a polyline at most `step` apart (a fast drag leaves no gaps)."""
    out = [points[0]]
    for a, b in zip(points, points[1:], strict=False):
        n = max(1, int(math.dist(a, b) / max(step, 1e-6)))
        out.extend((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
                   for k in range(1, n + 1))
    return out


def _metrics_markdown(rows: list[dict[str, Any]]) -> str:
    def f(v, fmt=".2f"):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
            else format(v, fmt)
    lines = ["| planner | status | time s | path m | min clear. m | infeasible | median ms |",
             "|---|---|---|---|---|---|---|"]
    for j, r in enumerate(rows):
        col = "#{:02x}{:02x}{:02x}".format(*render.RUN_COLOURS[j % len(render.RUN_COLOURS)])
        med = (r.get("step_time_ms") or {}).get("median")
        lines.append(f"| <span style='color:{col}'>■</span> {r['planner']} | {r['status']} "
                     f"| {f(r['t'], '.1f')} | {f(r['path_length'], '.1f')} | "
                     f"{f(r['min_clearance'])} | {r['infeasible_steps']} | {f(med)} |")
    return "\n".join(lines)


def shapely_translate(geom, dx: float, dy: float):
    import shapely.affinity

    return shapely.affinity.translate(geom, dx, dy)
