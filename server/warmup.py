"""The server's cold start: the numba kernels compiled in the background while the
server already answers, on the reference code meanwhile (planner/kernels.py).

`Warmup.start()` puts this process (and, through AUV_KERNELS, the job and field workers
it starts later) in the "when-ready" mode, starts `python -m planner.sim.warm` in a child
process unless every group is already compiled, reaps that child when it ends (no
zombie for the server's life), and loads each compiled group into this process in a
background thread as soon as its stamp appears, before any run uses it. `status()` says
where it is, for the page.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time
from typing import Any

from planner import kernels
from planner.sim import lifeline

log = logging.getLogger("server")
POLL_S = 0.5
NICE = 10  # the compile child's niceness
LIMIT_S = 30 * 60.0  # the loader gives up after this long (the reference stays in use)


class Warmup:
    def __init__(self, command: list[str] | None = None) -> None:
        self.command = command or [sys.executable, "-m", "planner.sim.warm"]
        self.t0 = time.monotonic()
        self.proc: subprocess.Popen | None = None
        self.returncode: int | None = None
        self.error: str | None = None
        self.loaded: dict[str, float] = {}  # group -> seconds after start it was ready
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> Warmup:
        kernels.set_mode("when-ready")
        kernels.own_loading()
        if not kernels.available():
            self.error = "numba is not installed: the reference code runs throughout"
            return self
        missing = [g for g in kernels.GROUPS if not kernels.stamp_path(g).exists()]
        if missing:
            # at a lower priority: the server's own requests and runs come first
            self.proc = lifeline.popen(  # it exits if this process is killed
                self.command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, text=True, preexec_fn=lambda: os.nice(NICE))
            self._spawn(self._reap, "kernels-compile-reaper")
        self._spawn(self._load, "kernels-loader")
        return self

    def _spawn(self, fn, name: str) -> None:
        th = threading.Thread(target=fn, name=name, daemon=True)
        th.start()
        self._threads.append(th)

    def _reap(self) -> None:
        """Wait for the compile child (so it never lingers as a zombie), keep its end."""
        proc = self.proc
        _, err = proc.communicate()
        proc.lifeline_close()
        self.returncode = proc.returncode
        if proc.returncode != 0 and not self._stop.is_set():
            tail = (err or "").strip().splitlines()[-1:] or ["no message"]
            self.error = (f"compiling the kernels failed (exit {proc.returncode}: "
                          f"{tail[0][:300]}); the reference code goes on")
            log.warning(self.error)

    def _load(self) -> None:
        from planner.sim.warm import warm_group

        for name in kernels.KERNELS:  # the reference copies, before any run asks for one
            if name != "planner.planners._kernel":
                kernels.reference(name)
        end = time.monotonic() + LIMIT_S
        while not self._stop.is_set() and time.monotonic() < end:
            for g in kernels.GROUPS:
                if g in self.loaded or not kernels.stamp_path(g).exists():
                    continue
                try:
                    warm_group(g)  # loads the compiled group from numba's cache
                except Exception as exc:
                    self.error = f"loading the compiled {g} kernels failed: {exc}"
                    log.warning(self.error)
                    return
                kernels.mark_ready(g)
                self.loaded[g] = time.monotonic() - self.t0
            if len(self.loaded) == len(kernels.GROUPS):
                return
            if self.returncode is not None and self.returncode != 0:
                return  # nothing more will come
            self._stop.wait(POLL_S)

    @property
    def done(self) -> bool:
        return len(self.loaded) == len(kernels.GROUPS)

    def status(self) -> dict[str, Any]:
        pending = [g for g in kernels.GROUPS if g not in self.loaded]
        return {"ready": not pending, "loaded": dict(self.loaded), "pending": pending,
                "compiling": self.proc is not None and self.returncode is None,
                "seconds": round(time.monotonic() - self.t0, 1), "error": self.error}

    def text(self) -> str | None:
        """What the page says while the reference runs (None once all is compiled)."""
        st = self.status()
        if st["ready"]:
            return None
        if st["error"]:
            return f"Kernels: {st['error']}."
        return ("The compiled kernels are being prepared (about a minute or two on a "
                "fresh machine; ready so far: " + (", ".join(st["loaded"]) or "none") +
                "). Runs use the reference code meanwhile: the same results, only slower.")

    def stop(self) -> None:
        self._stop.set()
        if self.proc is not None and self.returncode is None:
            self.proc.terminate()


def preload(_payload: object = None) -> bool:
    """Run in a job worker at start-up (submitted once per worker): the planner imported
    and, while the kernels compile, their reference copies loaded, so a first
    `POST /api/plan` does not pay for them."""
    import planner.sim.simulation  # noqa: F401
    from planner.planners.base import available

    available()
    if kernels.mode() == "when-ready":
        for name in kernels.KERNELS:
            if name != "planner.planners._kernel" and not kernels.ready(
                    kernels.GROUP_OF[name]):
                kernels.reference(name)
    return True
