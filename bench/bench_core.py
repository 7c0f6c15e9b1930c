"""Benchmark of the planner core (run on demand, not in the test suite).

    python bench/bench_core.py [--repeat 3]

Prints, on the 200 x 200 grids of the bundled scenarios (201 x 201 nodes):
  1. the MPC step time of each solver (median, p95), steps without a field update;
  2. the field update after the sonar reveals new cells, beside the bare scikit-fmm
     calls it makes (the ratio is our overhead);
  3. the added per-step cost of moving obstacles;
  4. whole-run wall time of each bundled scenario against its simulated time;
  5. the peak memory (RSS) of a whole run of each bundled scenario.
Targets (2-core machine): sampled median < 1 ms and p95 < 3 ms; field update within
1.3x of bare scikit-fmm; moving obstacles < 1 ms a step more; every scenario >= 50x
faster than real time; peak RSS < 400 MB.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
import skfmm

from planner.fields.barrier import max_distance
from planner.grid import seed_phi
from planner.planners.base import Observation
from planner.scenario import bundled_names, load_scenario
from planner.sim import Simulation

SCENARIOS = ["convergence", "narrow-waterway", "moving-obstacles", "coastal"]


def pct(a, q):
    return float(np.percentile(np.asarray(a), q))


def solver_steps(repeat: int) -> None:
    print("1. MPC step time on narrow-waterway (201 x 201 nodes), steps without a field update")
    for solver in ("sampled", "casadi"):
        ms = []
        for _ in range(repeat):
            sim = Simulation(load_scenario("narrow-waterway"), params={"solver": solver})
            for rec in sim.steps():
                if not rec.decision.field_updated:
                    ms.append(rec.planner_ms)
        print(f"   {solver:8s} median {np.median(ms):6.3f} ms   p95 {pct(ms, 95):6.3f} ms   "
              f"({len(ms)} steps)")


def field_updates(repeat: int) -> None:
    print("2. field update after a sonar scan reveals cells (narrow-waterway, 201 x 201)")
    sim = Simulation(load_scenario("narrow-waterway"))
    knowns = []
    while not sim.done and len(knowns) < 40:
        rec = sim.step()
        if rec.decision.field_updated and rec.k > 0:
            knowns.append(sim.sonar.known)
    pl = sim.planner
    g = pl.grid
    ours, bare = [], []
    for _ in range(repeat):
        for known in knowns:
            obs = Observation(0.0, 3, 2, 0, 0, 0, known, [])
            pl._version = None
            t = time.perf_counter()
            pl.update_fields(obs)
            ours.append(time.perf_counter() - t)
            # the scikit-fmm calls update_fields makes, on the same inputs
            phi = seed_phi(known.occ, known.raster.sd, g.res)
            d_clip = pl.params.alpha_clip * max_distance(phi, g.res)
            t = time.perf_counter()
            skfmm.travel_time(np.ma.MaskedArray(pl._phi_goal, known.occ), np.ones(g.shape),
                              dx=g.res, order=2)
            skfmm.distance(phi, dx=g.res, narrow=d_clip)
            bare.append(time.perf_counter() - t)
    o, b = np.median(ours) * 1e3, np.median(bare) * 1e3
    print(f"   update_fields median {o:6.2f} ms   bare scikit-fmm median {b:6.2f} ms   "
          f"ratio {o / b:4.2f}x   ({len(knowns)} maps x {repeat})")


def moving_cost(repeat: int) -> None:
    print("3. added per-step cost of moving obstacles (moving-obstacles, 2 tracked movers)")
    sim = Simulation(load_scenario("moving-obstacles"))
    states = []
    while not sim.done:
        rec = sim.step()
        if len(rec.tracked) == 2 and not rec.decision.field_updated:
            s = sim.state
            states.append(Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                                      list(sim.sonar.tracked), *sim.command))
    pl = sim.planner
    with_m, without = [], []
    movers = pl.barrier.movers
    for _ in range(repeat):
        for obs in states[::3]:
            box = pl.box(obs)
            pl.barrier.movers = movers
            t = time.perf_counter()
            pl.sampled(obs, box)
            with_m.append(time.perf_counter() - t)
            pl.barrier.movers = []
            t = time.perf_counter()
            pl.sampled(obs, box)
            without.append(time.perf_counter() - t)
    pl.barrier.movers = movers
    a, b = np.median(with_m) * 1e3, np.median(without) * 1e3
    print(f"   with movers {a:6.3f} ms   without {b:6.3f} ms   added {a - b:6.3f} ms a step")


def whole_runs(repeat: int) -> None:
    print("4. whole runs (median of repeats): wall time against simulated time")
    for name in SCENARIOS:
        walls, m = [], None
        for _ in range(repeat):
            t = time.perf_counter()
            m = Simulation(load_scenario(name)).run().metrics
            walls.append(time.perf_counter() - t)
        w = float(np.median(walls))
        print(f"   {name:17s} sim {m.travel_time:7.2f} s   wall {w:6.3f} s   "
              f"{m.travel_time / w:6.1f}x real time   {m.status}, clearance "
              f"{m.min_clearance}, length {m.path_length:.1f} m, {m.field_updates} updates")


def peak_memory() -> None:
    print("5. peak RSS of a whole run (fresh process each)")
    code = ("import resource,sys; from planner.scenario import load_scenario; "
            "from planner.sim import run; run(load_scenario(sys.argv[1])); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    for name in SCENARIOS:
        out = subprocess.run([sys.executable, "-c", code, name], capture_output=True,
                             text=True, check=True, timeout=600)
        print(f"   {name:17s} {int(out.stdout.split()[-1]) / 1024:6.1f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    assert set(SCENARIOS) <= set(bundled_names())
    solver_steps(max(1, args.repeat - 2))
    field_updates(args.repeat)
    moving_cost(args.repeat)
    whole_runs(args.repeat)
    peak_memory()


if __name__ == "__main__":
    main()
