"""A real `auv-sandbox serve` on free loopback ports, for tests and benchmarks."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from tests.helpers.rest import free_port

ROOT = Path(__file__).resolve().parents[2]


class Serve:
    """`serve` started with `args` (after the ports) and `env` on top of os.environ;
    `base` is the API's address, `viser` the live view's page, `proc` the process."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None,
                 timeout: float = 90.0, drop_env: tuple[str, ...] = ()):
        port, vport = free_port(), free_port()
        e = {k: v for k, v in os.environ.items() if k not in drop_env}
        e.update(env or {})
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "planner", "serve", "--port", str(port), "--viser-port",
             str(vport), *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, env=e, cwd=ROOT)
        deadline, line = time.time() + timeout, ""
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if "AUV sandbox: open" in line or (not line and self.proc.poll() is not None):
                break
        m = re.search(r"live view on port (\d+)", line)
        if not m:
            self.stop()
            raise RuntimeError(f"serve did not start: {line!r}")
        self.port, self.viser_port = port, int(m.group(1))
        self.base = f"http://127.0.0.1:{port}"
        self.viser = f"http://127.0.0.1:{self.viser_port}/"

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
