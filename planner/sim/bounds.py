"""The bounds of a run and of a batch, in one light module: the command line states them
in its help without importing the library (startup time), and `planner.sim.run` enforces them.
"""

from __future__ import annotations

import os

WALL_LIMIT_S = 600.0  # a single run stops (status "wall-timeout") after this long
MAX_RUNS = 2000  # a sweep larger than this is refused
MAX_WORKERS = 8
COMPARISON_PLANNERS = ("astar", "fmm", "qlearning", "mpc-apfcbf", "mpc-dc", "mpc-fmcbf")
GENERATOR_KINDS = ("islands", "channels", "maze", "crossing")  # planner.worlds.generate


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 2))
