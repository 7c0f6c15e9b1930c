"""Compile every kernel (or load it from numba's cache) before a user presses Play:
`python -m planner.planners.warm` (.ci/setup, `auv-sandbox serve`) runs the 2D ones
(planner/planners/_kernel.py `warm_up`: the MPC step, the simulator's, the incremental
fields') and a 3D world's (planner/planners/_kernel3d.py `warm_up`)."""

from __future__ import annotations

import time


def warm_up() -> float:
    """Both warm-ups; returns the seconds they took."""
    from planner.planners import _kernel, _kernel3d

    t0 = time.perf_counter()
    _kernel.warm_up()
    _kernel3d.warm_up()
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"compiled kernels (2D and 3D) ready in {warm_up():.1f} s")
