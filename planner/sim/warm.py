"""Compile the numba kernels group by group into numba's on-disk cache (each group's
stamp written once it is there), or load them into this process: what lets processes in
the "when-ready" mode (planner/kernels.py) use them.

`python -m planner.sim.warm` is what `auv-sandbox serve` and `auv-sandbox api` run in a
child process while they already serve, on the reference code meanwhile
(server/warmup.py); `warm_group(group)` is how the server then loads each group into its
own process before it uses it."""

from __future__ import annotations

import os
import time

import numpy as np

from planner import kernels


def _arrival() -> None:
    from planner.fields.arrival_time import goal_phi
    from planner.fields.incremental_tc import IncrementalArrival

    grid, occ, goal = _tiny()
    phi = goal_phi(grid, goal)[0]
    eager, lazy = IncrementalArrival(grid, goal, phi), IncrementalArrival(grid, goal, phi,
                                                                          lazy=True)
    for o in (occ, _grown(occ)):  # the second scan re-marched, eager and lazy
        eager.update(o)
        lazy.update(o, at=(2.0, 2.0, 0.5))
        lazy.ensure(9.0, 9.0, 0.5)
        lazy.completed()


def _barrier() -> None:
    from planner.fields.incremental import IncrementalBarrier

    grid, occ, _ = _tiny()
    for d_clip in (None, 2.0):  # the paper's relative band (max(d)) and a fixed one
        h = IncrementalBarrier(grid, d_clip=d_clip)
        sd = None
        for o in (occ, _grown(occ), _grown(_grown(occ))):
            sd = np.where(o, -np.inf, np.inf) if sd is None else sd
            h.update(o, sd)


def _search() -> None:
    from planner.planners import _kernel
    from planner.world.grid import Grid

    grid = Grid.for_map(4.0, 4.0, 0.5)
    h, T = np.ones(grid.shape), np.zeros(grid.shape)
    cfg = _kernel.config(2.0, 2.0, 0.0, dt=0.1, horizon=3, grid=grid, t0=0.0,
                         mover_time_scale=1.0, Q=1.0, Qp=1.0, R=0.1, gamma=0.1,
                         heading_weight=0.0)
    _kernel.evaluate(cfg, np.zeros(2), np.zeros(2), h, T, _kernel._NO_MOVERS)
    _kernel.sampled(cfg, (0.0, 1.0, -0.1, 0.1), 3, 3, 3, True, 1e-9, h, T,
                    _kernel._NO_MOVERS)


def _vehicle() -> None:
    kernels.module("planner.vehicle._kernel").warm_up()


def _clearance() -> None:
    kernels.module("planner.world._clearance_kernel").warm_up()


def _dc() -> None:
    from planner.planners.dc import circle_distance

    grid, _, _ = _tiny()
    circle_distance(np.array([[6.0, 6.0, 1.5], [3.0, 9.0, 1.0]]), grid, 2.0, compiled=True)


WARMUPS = {"arrival": _arrival, "barrier": _barrier, "search": _search,
           "vehicle": _vehicle, "clearance": _clearance, "dc": _dc}


def _tiny():
    from planner.world.grid import Grid

    grid = Grid.for_map(12.0, 12.0, 0.5)
    occ = np.zeros(grid.shape, bool)
    occ[4:8, 4:8] = True
    return grid, occ, (10.0, 10.0)


def _grown(occ: np.ndarray) -> np.ndarray:
    out = occ.copy()
    cols = np.flatnonzero(out.any(axis=0))
    out[4:8, min(cols[-1] + 1, out.shape[1] - 1)] = True
    return out


def warm_group(group: str) -> float:
    """Compile `group`'s kernels (or load them from numba's cache) in this thread, by
    calling them as runs do; returns the seconds it took."""
    t0 = time.perf_counter()
    with kernels.forced(group):
        WARMUPS[group]()
    return time.perf_counter() - t0


def compile_all() -> float:
    """Every group in turn, its stamp written as soon as it is compiled; then a few steps
    of real runs (the argument types they pass). Returns the seconds it took."""
    t0 = time.perf_counter()
    kernels.set_mode("compiled")
    for group in kernels.GROUPS:
        warm_group(group)
        path = kernels.stamp_path(group)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(f"compiled in {time.perf_counter() - t0:.1f} s\n")
        os.replace(tmp, path)
        print(f"{group}: {time.perf_counter() - t0:.1f} s", flush=True)
    _warm_up_runs()
    from planner.planners import _kernel3d  # a 3D world's kernels, after every 2D group

    _kernel3d.warm_up()
    print(f"depth: {time.perf_counter() - t0:.1f} s", flush=True)
    return time.perf_counter() - t0


def _warm_up_runs() -> None:
    """A few steps of real runs: every kernel with the argument types a run passes
    (local sensing, moving obstacles, MPC-DC's circles, a coast)."""
    from planner.contract.scenario import load_scenario
    from planner.sim.simulation import Simulation

    for name, planner in (("moving-obstacles", "mpc-fmcbf"), ("narrow-waterway", "mpc-dc"),
                          ("coastal", "mpc-fmcbf")):
        sim = Simulation(load_scenario(name), planner)
        for _ in range(25):
            if sim.done:
                break
            sim.step()


if __name__ == "__main__":
    from planner.sim.lifeline import watch_parent

    watch_parent(warm=None)  # started by a server (server/warmup.py): end with it
    print(f"compiled kernels ready in {compile_all():.1f} s ({kernels.cache_dir()})")
