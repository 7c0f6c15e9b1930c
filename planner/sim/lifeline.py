"""The worker processes' lifeline to the process that started them.

A pool worker whose parent is killed (SIGKILL: no one is left to stop the pool) must
exit by itself. This module imports the standard library only, so that a pool's
initializer (`watch_parent`) runs before the worker's heavy imports: a parent killed
while the worker is still starting is noticed at once, not after numpy and the planners
have loaded (and never, when the worker then took PID 1 for its parent).

A child started with `subprocess` instead (the kernels' compile, server/warmup.py) has no
sentinel: `popen` gives it the read end of a pipe whose write end only the parent holds
(its number in AUV_LIFELINE_FD), and `watch_parent` in the child exits when that pipe
reads end-of-file, which the kernel makes happen however the parent dies.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import multiprocessing.connection
import os
import subprocess
import threading

WARM_IMPORT = "planner.sim.simulation"  # the first run is not slower than the next
LIFELINE_FD = "AUV_LIFELINE_FD"


def parent_alive() -> bool:
    """True while the process that started this one is alive: its sentinel (a pipe the
    parent holds open) is not readable, and our parent pid is still its pid."""
    parent = mp.parent_process()
    if parent is None:
        return True  # not a multiprocessing child: nothing to watch
    if os.getppid() != parent.pid:
        return False
    return not mp.connection.wait([parent.sentinel], timeout=0)


def watch_parent(warm: str | None = WARM_IMPORT) -> None:
    """Pool initializer (and a `popen` child's first call): exit now if the parent is
    already gone, exit the moment it dies (a thread waits on its sentinel, or on the
    lifeline pipe), then import `warm` once."""
    fd = os.environ.pop(LIFELINE_FD, None)
    if fd is not None and mp.parent_process() is None:
        _watch_pipe(int(fd))
    elif not parent_alive():
        os._exit(1)
    parent = mp.parent_process()
    if parent is not None:
        def watch() -> None:
            mp.connection.wait([parent.sentinel])
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="parent-watch").start()
    if warm:
        importlib.import_module(warm)


def _watch_pipe(fd: int) -> None:
    def watch() -> None:
        try:
            while os.read(fd, 512):  # the parent never writes: this returns b"" at its end
                pass
        except OSError:
            pass
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def popen(command: list[str], **kwargs) -> subprocess.Popen:
    """`subprocess.Popen(command, **kwargs)` with a lifeline: the child exits when this
    process dies if it calls `watch_parent()`. Call `proc.lifeline_close()` once the child
    is reaped (it closes this process's end of the pipe, once)."""
    read, write = os.pipe()  # neither end is inherited but the one passed
    env = dict(kwargs.pop("env", None) or os.environ)
    env[LIFELINE_FD] = str(read)
    try:
        proc = subprocess.Popen(command, env=env, pass_fds=(read,), **kwargs)
    except BaseException:
        os.close(write)
        raise
    finally:
        os.close(read)
    held = [write]

    def close() -> None:
        while held:
            os.close(held.pop())

    proc.lifeline_close = close  # type: ignore[attr-defined]
    return proc
