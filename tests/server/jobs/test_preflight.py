"""`auv-sandbox api` / `serve` refuse to start, with exit code 2 and a one-line reason,
when the port is taken, the data folder is in use or the Dask scheduler is not there."""

from __future__ import annotations

import socket
import time

import psutil

from planner.cli import main
from server.app import _lock_data_dir
from server.jobs.preflight import problems
from tests.helpers.rest import test_settings


def test_busy_port_exits_2_for_api_and_serve(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("AUV_DATA_DIR", str(tmp_path))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        for cmd in ("api", "serve"):
            assert main([cmd, "--port", str(port)]) == 2
            err = capsys.readouterr().err
            assert f"--port {port}" in err and "Traceback" not in err


def test_data_folder_in_use_and_missing_scheduler_are_named(tmp_path):
    fd = _lock_data_dir(tmp_path)  # what a running server holds
    try:
        settings = test_settings(tmp_path, dask_scheduler="tcp://127.0.0.1:1")
        msgs = problems(settings, "127.0.0.1", 0)
    finally:
        import os

        os.close(fd)
    assert any(m.startswith("AUV_DATA_DIR=") and "another server" in m for m in msgs)
    assert any(m.startswith("AUV_DASK_SCHEDULER=") for m in msgs)
    assert problems(test_settings(tmp_path), "127.0.0.1", 0) == []


def test_a_port_held_only_by_a_time_wait_socket_is_free(tmp_path):
    """After a server closed an idle keep-alive connection, the port has a TIME-WAIT socket
    for about a minute; a restart on it must not be refused (issue 20, point 7)."""
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn listens
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = listener.accept()
    conn.close()  # the server closes first: its side goes to TIME-WAIT
    client.settimeout(10)
    assert client.recv(1) == b""  # the server's FIN has arrived
    client.close()
    listener.close()
    deadline = time.monotonic() + 10
    while conn_state(port) != "TIME-WAIT":  # the client's FIN reaches the server side
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert problems(test_settings(tmp_path), "127.0.0.1", port) == []


def conn_state(port: int) -> str | None:
    for c in psutil.net_connections("tcp4"):
        if c.laddr and c.laddr.port == port:
            return {"TIME_WAIT": "TIME-WAIT"}.get(c.status, c.status)
    return None
