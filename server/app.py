"""The FastAPI app and its lifespan: store, recovery, executor, job runner.

`create_app(settings, lifespan_hooks=[...])` is the one way to build the app; other
faces of the server (the live view) pass their own lifespan hooks, which are entered
after the API's startup and left before its shutdown, and add their own routers.
"""

from __future__ import annotations

import fcntl
import logging
import os
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import AbstractAsyncContextManager, AsyncExitStack, asynccontextmanager
from pathlib import Path

import anyio
from fastapi import FastAPI
from fastapi_offline import FastAPIOffline

from server.api import openapi
from server.api.middleware import BodyLimit, CrashGuard, HostCheck, accepted_hosts, is_loopback
from server.api.openapi import MethodCheck
from server.api.problems import install_handlers
from server.api.redoc import install_redoc
from server.api.routes import classes, coast, fields, jobs, meta, plan, scenarios
from server.jobs.coastwork import coast_lane
from server.jobs.execution import make_executor
from server.jobs.fieldwork import render
from server.jobs.lane import WorkLane
from server.jobs.runner import JobRunner
from server.jobs.store import Store
from server.settings import Settings

log = logging.getLogger("server")

LifespanHook = Callable[[FastAPI], AbstractAsyncContextManager]


class DataDirInUse(RuntimeError):
    pass


def _lock_data_dir(data_dir: Path) -> int:
    """One server per data folder: recovery would otherwise requeue a live server's runs."""
    data_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(data_dir / "server.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DataDirInUse(f"another server is using AUV_DATA_DIR={data_dir}") from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def create_app(settings: Settings | None = None, *,
               lifespan_hooks: Sequence[LifespanHook] = ()) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        lock = _lock_data_dir(settings.data_dir)
        executor = runner = store = fields_pool = coast_work = None
        if not is_loopback(settings.host) and settings.api_token is None:
            log.warning("AUV_API_TOKEN is not set: anyone who can reach %s may create and "
                        "cancel jobs; set it to require 'Authorization: Bearer <token>'",
                        settings.host)
        try:
            store = Store(settings.db_path, settings.store_wait_s,
                          fresh=settings.fresh_store, max_run_bytes=settings.max_run_result_bytes)
            summary = store.recover(settings.max_run_attempts)
            if summary["interrupted_runs"]:
                log.warning("recovered %d runs interrupted by the last shutdown",
                            summary["interrupted_runs"])
            executor = await anyio.to_thread.run_sync(make_executor, settings)
            runner = JobRunner(store, executor, settings)
            runner.start()
            app.state.fields_pool = fields_pool = WorkLane(render, settings.fields_workers,
                                                           settings.fields_concurrency)
            app.state.coast_lane = coast_work = coast_lane()
            app.state.store, app.state.executor, app.state.runner = store, executor, runner
            async with AsyncExitStack() as stack:
                for hook in lifespan_hooks:
                    await stack.enter_async_context(hook(app))
                yield
        finally:
            for lane in (fields_pool, coast_work):
                if lane is not None:
                    await anyio.to_thread.run_sync(lane.close)
            if runner is not None:
                await anyio.to_thread.run_sync(runner.stop)
            if executor is not None:
                await anyio.to_thread.run_sync(executor.close)
            if store is not None:
                await anyio.to_thread.run_sync(store.close)
            os.close(lock)  # releases the flock

    from planner import __version__

    # The docs pages' JavaScript and CSS come from the fastapi-offline package, served at
    # /static-offline-docs on this server: /docs works in an offline classroom.
    app = FastAPIOffline(
        redoc_url=None,  # /redoc: server/api/redoc.py (ReDoc's own logo, offline too)
        title="AUV sandbox API",
        version=__version__,
        summary="Plan AUV runs with MPC-FMCBF and the planners it is compared with.",
        description="Scenarios follow the file contract (docs/scenario-format.md); errors "
                    "are RFC 9457 problem details naming the field. See docs/api.md.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    install_redoc(app)
    install_handlers(app)
    openapi.install(app, settings)
    app.add_middleware(MethodCheck)  # a method the schema does not list: 405 with Allow
    app.add_middleware(CrashGuard)  # innermost: sees every unexpected error first
    app.add_middleware(BodyLimit, max_bytes=settings.max_request_bytes)
    app.add_middleware(HostCheck, hosts=accepted_hosts(settings.host, settings.allowed_hosts))
    for module in (plan, scenarios, coast, fields, jobs, meta, classes):
        app.include_router(module.router)
    return app
