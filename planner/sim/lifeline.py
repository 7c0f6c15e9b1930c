"""The worker processes' lifeline to the process that started them.

A pool worker whose parent is killed (SIGKILL: no one is left to stop the pool) must
exit by itself. This module imports the standard library only, so that a pool's
initializer (`watch_parent`) runs before the worker's heavy imports: a parent killed
while the worker is still starting is noticed at once, not after numpy and the planners
have loaded (and never, when the worker then took PID 1 for its parent).
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import multiprocessing.connection
import os
import threading

WARM_IMPORT = "planner.sim.simulation"  # the first run is not slower than the next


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
    """Pool initializer: exit now if the parent is already gone, exit the moment it dies
    (a thread waits on its sentinel), then import `warm` once."""
    if not parent_alive():
        os._exit(1)
    parent = mp.parent_process()
    if parent is not None:
        def watch() -> None:
            mp.connection.wait([parent.sentinel])
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="parent-watch").start()
    if warm:
        importlib.import_module(warm)
