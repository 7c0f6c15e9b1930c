"""The live view inside the FastAPI app: its lifespan hook and its routers.

`live_hook(...)` is passed to `server.app.create_app(lifespan_hooks=[...])`: it starts
the session manager and the viser server when the app starts and stops them when it
stops. `live_router(...)` serves the landing page (`GET /`, from `static/`), the static
files and a few read-only session endpoints (`/live/...`).
"""

from __future__ import annotations

import html
import logging
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, HTTPException, Request
from fastapi.responses import HTMLResponse, PlainTextResponse
from fastapi.staticfiles import StaticFiles

from planner.contract.scenario import Scenario, bundled_names
from server.api.middleware import accepted_hosts
from server.api.problems import responses  # the problem bodies, in the OpenAPI schema
from server.live.rest_jobs import InProcessJobs
from server.live.view import LiveServer
from server.session.classroom import ClassError, Classroom
from server.session.manager import SessionManager
from server.session.session import SessionLimits
from server.session.shares import Shares
from server.warmup import Warmup

log = logging.getLogger("server.live")


def static_dir() -> Path:
    """The repo's static/ folder, or the copy installed inside the package."""
    here = Path(__file__).resolve().parent.parent
    for cand in (here.parent / "static", here / "_static"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("static/ folder not found")


class Live:
    """What the hook starts: the manager and the viser server (filled in at startup)."""

    def __init__(self, scenario: Scenario | None, host: str, viser_port: int,
                 rest_url: str | None, max_sessions: int = 40,
                 idle_timeout_s: float = 30 * 60, fps: float = 12.5,
                 limits: SessionLimits | None = None,
                 on_ready: Callable[[Live], None] | None = None,
                 warmup: Warmup | None = None, memory_mb: float | None = None):
        self.scenario = scenario
        self.host, self.viser_port, self.rest_url = host, viser_port, rest_url
        self.max_sessions, self.idle_timeout_s, self.fps = max_sessions, idle_timeout_s, fps
        self.limits = limits
        self.on_ready = on_ready
        self.warmup = warmup  # the kernels' background compile (server/warmup.py)
        self.memory_mb = memory_mb  # the live sessions' memory budget (None: half the RAM)
        self.manager: SessionManager | None = None
        self.server: LiveServer | None = None
        self.classroom = Classroom()
        self.shares = Shares()

    def hook(self, app: FastAPI):
        @asynccontextmanager
        async def lifespan() -> AsyncIterator[None]:
            limits = self.limits
            if limits is None and hasattr(app.state, "settings"):  # the REST API's limits
                limits = SessionLimits.from_settings(app.state.settings)
            self.manager = SessionManager(self.scenario, max_sessions=self.max_sessions,
                                          idle_timeout_s=self.idle_timeout_s,
                                          limits=limits, memory_mb=self.memory_mb)
            self.manager.start()
            app.state.classroom = self.classroom  # the class boards' REST routes read it
            if self.warmup is not None:
                prestart_workers(app)
            st = getattr(app.state, "settings", None)
            hosts = (accepted_hosts(self.host, st.allowed_hosts) if st is not None
                     else accepted_hosts(self.host))
            self.server = LiveServer(self.manager, self.host, self.viser_port, self.fps,
                                     self.rest_url, submit_job=job_submitter(app),
                                     hosts=hosts, classroom=self.classroom,
                                     shares=self.shares)
            self.server.warmup = self.warmup
            self.server.start()
            app.state.live = self
            if self.server.port != self.viser_port:
                log.warning("viser port %d was busy; using %d", self.viser_port,
                            self.server.port)
            if self.on_ready is not None:
                self.on_ready(self)
            try:
                yield
            finally:
                self.server.stop()
                self.manager.stop()
                if self.warmup is not None:
                    self.warmup.stop()
        return lifespan()


def prestart_workers(app: FastAPI) -> None:
    """Start the job workers now, with the planner (and, while the kernels compile, its
    reference code) loaded, instead of at the first plan or job."""
    runner = getattr(app.state, "runner", None)
    ex = getattr(runner, "executor", None)
    if ex is None or getattr(ex, "kind", "") != "local":
        return
    from server.warmup import preload

    for _ in range(ex.capacity()):
        ex.submit(preload, None)


def job_submitter(app: FastAPI) -> InProcessJobs | None:
    """The job service called in-process under the token rule (`InProcessJobs`), or None
    when the app has no job service."""
    if not hasattr(app.state, "store"):
        return None
    return InProcessJobs(app)


def live_router(live: Live) -> APIRouter:
    router = APIRouter(tags=["live"])

    @router.get("/", response_class=HTMLResponse, include_in_schema=False)
    def landing(request: Request) -> HTMLResponse:
        page = (static_dir() / "index.html").read_text(encoding="utf-8")
        port = live.server.port if live.server else live.viser_port
        items = "\n".join(
            f'<li><a href="/api/scenarios/{html.escape(n)}">{html.escape(n)}</a></li>'
            for n in bundled_names())
        return HTMLResponse(page.replace("{{VISER_PORT}}", str(port))
                            .replace("{{SCENARIOS}}", items))

    @router.get("/class/{code}", response_class=HTMLResponse, include_in_schema=False)
    def board(code: str) -> HTMLResponse:
        """A class's board: its students' finished runs, a table and a scatter of
        clearance against time, updated live (from GET /api/classes/{code}/runs)."""
        try:
            c = live.classroom.get(code)
        except ClassError as exc:
            return HTMLResponse(f"<!doctype html><title>No such class</title><p>"
                                f"{html.escape(str(exc))}</p><p><a href='/'>The sandbox</a>"
                                "</p>", status_code=404)
        page = (static_dir() / "board.html").read_text(encoding="utf-8")
        return HTMLResponse(page.replace("{{CODE}}", html.escape(c.code)))

    @router.get("/live/kernels")
    def kernels_state() -> dict[str, Any]:
        """Whether the compiled kernels are ready (on a fresh machine they compile in the
        background for a minute or two; runs use the reference code meanwhile)."""
        if live.warmup is None:
            return {"ready": True, "loaded": {}, "pending": [], "compiling": False,
                    "seconds": 0.0, "error": None, "text": None}
        return {**live.warmup.status(), "text": live.warmup.text()}

    @router.get("/live/config")
    def config() -> dict[str, Any]:
        """Where the live view listens."""
        return {"viser_port": live.server.port if live.server else live.viser_port}

    @router.get("/live/stats")
    def stats() -> dict[str, Any]:
        """The tabs open (`views`, the light follow pages among them: `light_views`),
        frames sent to the browsers so far (render ticks that sent something), render
        ticks run, the ticks' wall time (median, p95, max) and CPU time (median) over the
        last 200 of each tab, and this process's memory and CPU seconds so far
        (benchmarks)."""
        rss = 0.0
        try:
            with open("/proc/self/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        rss = int(line.split()[1]) / 1024.0
        except OSError:
            pass
        views = live.server.views if live.server else {}
        tick = live.server.tick_ms() if live.server else {}
        from server.live.lite import lite_feeds

        light = sum(len(f.subs) for f in lite_feeds(live.server)) if live.server else 0
        return {"views": len(views) + light, "light_views": light,
                "sessions": len(live.manager.list()) if live.manager else 0,
                "frames_sent": live.server.frames_sent() if live.server else 0,
                "ticks": live.server.ticks() if live.server else 0, "rss_mb": rss,
                "cpu_s": time.process_time(),
                "render_tick_ms": tick.get("wall", 0.0),
                "render_tick_p95_ms": tick.get("wall_p95", 0.0),
                "render_tick_max_ms": tick.get("wall_max", 0.0),
                "render_tick_cpu_ms": tick.get("cpu", 0.0)}

    def _manager() -> SessionManager:
        if live.manager is None:
            raise HTTPException(503, "the live view is not running")
        return live.manager

    @router.get("/live/sessions", responses=responses(503))
    def sessions() -> list[dict[str, Any]]:
        """The open live sessions (one per browser tab); `behind_s`: how many seconds a
        playing simulation's next step is overdue (0 while it keeps real time at its
        speed; null when not playing at a real-time-ish speed)."""
        return [s.listing() for s in _manager().list()]

    def _session(session_id: str):
        try:
            return _manager().get(session_id)
        except KeyError:
            raise HTTPException(404, f"no live session '{session_id}'") from None

    @router.get("/live/sessions/{session_id}/scenario", response_class=PlainTextResponse,
                responses=responses(404, 503))
    def session_scenario(session_id: str) -> PlainTextResponse:
        """The session's current world in the scenario file format (send it to
        POST /api/jobs or save it)."""
        return PlainTextResponse(_session(session_id).world.dumps(), media_type="application/json")

    @router.get("/live/sessions/{session_id}/state", responses=responses(404, 503))
    def session_state(session_id: str) -> dict[str, Any]:
        """The session's live readouts, planner parameters and frame counter."""
        fr = _session(session_id).frame()
        params = {k: fr.params[k] for k in ("gamma", "alpha_clip", "horizon", "u_max",
                                            "r_max", "dt") if k in fr.params}
        r = fr.readouts
        return {"readouts": {k: (v if v == v else None) if isinstance(v, float) else v
                             for k, v in r.items()},
                "planner_params": params, "x": fr.main.x, "y": fr.main.y,
                "trail_len": len(fr.main.trail), "playing": fr.playing,
                "world_version": fr.world_version, "barrier_steps": list(fr.barrier_steps),
                "runs": [{"planner": x.planner, "status": x.status, "x": x.x, "y": x.y,
                          "k": x.k, "edited": x.edited} for x in fr.runs],
                "sensing": sensing_state(fr.main.sensing)}

    return router


def sensing_state(sf) -> dict[str, Any] | None:
    """The main run's echoes and tracks in plain JSON (None without noise or tracking)."""
    if sf is None:
        return None
    return {"scan": sf.scan, "echoes": len(sf.echoes),
            "tracks": [{"source": t.source, "x": t.x, "y": t.y, "vx": t.vx, "vy": t.vy,
                        "cov": t.cov.tolist(), "true_x": t.true_x, "true_y": t.true_y}
                       for t in sf.tracks]}


def mount_static(app: FastAPI) -> None:
    app.mount("/static", StaticFiles(directory=static_dir()), name="static")


def build_app(live: Live, settings: Any = None) -> FastAPI:
    """The REST app (server.app.create_app) with the live view's hook and routers."""
    from server.app import create_app

    app = create_app(settings, lifespan_hooks=[live.hook])
    app.include_router(live_router(live))
    from server.live.lite_routes import lite_router

    app.include_router(lite_router(live))
    mount_static(app)
    return app
