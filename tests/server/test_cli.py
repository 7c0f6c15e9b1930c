"""`auv-sandbox api`: registered through the entry point, bad input exits 2."""

from __future__ import annotations

import subprocess
import sys


def _run(*args: str, **env: str) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "planner", *args], capture_output=True,
                          text=True, timeout=60, env={**os.environ, **env})


def test_api_command_is_listed():
    out = _run("api", "--help")
    assert out.returncode == 0 and "--host" in out.stdout and "--port" in out.stdout


def test_bad_port_exits_2():
    out = _run("api", "--port", "http")
    assert out.returncode == 2 and "--port" in out.stderr


def test_bad_setting_exits_2_naming_it(tmp_path):
    out = _run("api", "--port", "8123", AUV_WORKERS="many", AUV_DATA_DIR=str(tmp_path))
    assert out.returncode == 2 and "AUV_WORKERS" in out.stderr
