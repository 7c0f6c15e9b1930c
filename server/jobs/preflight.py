"""Checks made before a server starts, so that the usual mistakes give a one-line
message and exit code 2 instead of a traceback from inside uvicorn's startup."""

from __future__ import annotations

import fcntl
import os
import socket
from urllib.parse import urlparse

from server.jobs.store import StoreDamaged, check_store
from server.settings import Settings


def problems(settings: Settings, host: str, port: int) -> list[str]:
    out = []
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            # as uvicorn binds: a TIME-WAIT socket of the last run does not hold the port,
            # a listening server still does
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as exc:
        out.append(f"--port {port}: cannot listen on {host}:{port} ({exc.strerror})")
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(settings.data_dir / "server.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except BlockingIOError:
            out.append(f"AUV_DATA_DIR={settings.data_dir}: another server is using it")
        finally:
            os.close(fd)
    except OSError as exc:
        out.append(f"AUV_DATA_DIR={settings.data_dir}: {exc.strerror}")
    try:
        check_store(settings.db_path, settings.fresh_store)
    except StoreDamaged as exc:
        out.append(str(exc))
    if settings.dask_scheduler:
        url = urlparse(settings.dask_scheduler)
        try:
            socket.create_connection((url.hostname, url.port or 8786), timeout=3).close()
        except (OSError, TypeError, ValueError) as exc:
            out.append(f"AUV_DASK_SCHEDULER={settings.dask_scheduler}: no scheduler answers "
                       f"({getattr(exc, 'strerror', None) or exc})")
    return out
