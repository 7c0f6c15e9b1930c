"""Benchmark of MPC-FMCBF in 3D (issue 22, point 8; run on demand, not in the tests).

    python bench/bench_depth.py [--json] [--time S] [--worlds A,B] [--skip-grid]

1. The 201 x 201 x 41 grid (100 m x 100 m x 20 m at 0.5 m): the bundled `seamount`
   world at 0.5 m cells and layers, local sonar, run in closed loop (cut at `--time`
   simulated seconds, default: to the end), then every scan's known map replayed
   through fresh incremental fields in one process:
   - step_ms: the MPC step without its field update (the compiled search over (u, r, w)),
     median and p95 over the run's steps; target median <= 0.5 ms;
   - update_ms: the field update after a scan (h and T_C, as the run does them: on two
     threads), median and p95 over the replayed scans, and one after the other
     (`sequential`), h alone and T_C alone;
   - bare_ms: one bare full-grid scikit-fmm call on those scans' known maps (median):
     `distance` (h's march, order 2, no band) and `travel_time` (T_C's); the ratios
     update / bare, target <= 0.5;
   - peak_rss_mb: the process's peak resident memory; target <= 2048.
2. Every bundled 3D world (`--worlds`, default all): the run's realtime factor (simulated
   time over wall time) and over CPU time (which the machine's load inflates less), its
   outcome; target >= 20x.
No adaptive refinement is used (every field is on the full grid), so there is no
refinement error to bound. The load average is printed beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

import numpy as np
import skfmm

from planner.contract.scenario import bundled_names, load_scenario
from planner.fields.arrival3d import goal_phi3d
from planner.fields.incremental3d import IncrementalArrival3D, IncrementalBarrier3D
from planner.sim.simulation3d import make_simulation
from planner.world.grid3d import seed_phi3d


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def summary(ms: list[float]) -> dict[str, float]:
    if not ms:
        return {"median": 0.0, "p95": 0.0}
    return {"median": round(float(np.median(ms)), 3),
            "p95": round(float(np.percentile(ms, 95)), 3), "n": len(ms)}


def big_world():
    """The seamount world at 0.5 m cells and layers: 201 x 201 x 41 nodes."""
    sc = load_scenario("seamount")
    d = sc.model_dump(mode="json")
    d["map"]["resolution"] = 0.5
    d["map"]["depth"]["resolution"] = 0.5
    d["name"] = "seamount-0.5m"
    from planner.contract.scenario import parse_scenario

    return parse_scenario(d)


def grid_bench(cut: float | None) -> dict:
    sc = big_world()
    sim = make_simulation(sc)
    g = sim.world.grid
    scans = []  # (known occ, the pose the planner had) at every field update
    steps_ms = []
    c0, w0 = time.process_time(), time.perf_counter()
    last = None
    while not sim.done and (cut is None or sim.t < cut):
        rec = sim.step()  # (its scan came first: the known map it planned on is this one)
        d = rec.decision
        steps_ms.append(rec.planner_ms - d.field_ms)
        known = sim.sonar.known
        if known.version != last:
            scans.append((known.occ, (rec.x, rec.y, rec.z)))
            last = known.version
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    m = sim.result(wall).metrics
    pl = sim.planner
    reach = pl.fields.reach(sim.observation(), pl.heave)[3]
    raster = sim.world.cspace
    goal = (sc.goal.x, sc.goal.y, sc.goal.z)
    phi_goal = goal_phi3d(g, goal)
    # replay: the first map builds the fields (a full march), every later one updates
    modes: dict[str, list[float]] = {"threaded": [], "sequential": [], "h": [], "T_C": []}
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:
        for mode in modes:
            h = IncrementalBarrier3D(g, pl.params.alpha_clip, pl.params.d_clip)
            tc = IncrementalArrival3D(g, goal, phi_goal, pl.params.fmm_order, lazy=True)
            for i, (occ, (x, y, z)) in enumerate(scans):
                t0 = time.perf_counter()
                if mode == "threaded":
                    f = pool.submit(h.update, occ, raster.sd)
                    tc.update(occ, at=(x, y, z, reach))
                    f.result()
                elif mode == "sequential":
                    h.update(occ, raster.sd)
                    tc.update(occ, at=(x, y, z, reach))
                elif mode == "h":
                    h.update(occ, raster.sd)
                else:
                    tc.update(occ, at=(x, y, z, reach))
                if i:
                    modes[mode].append((time.perf_counter() - t0) * 1e3)
    picks = scans[1::max(1, len(scans) // 3)][:3]  # three scans spread over the run
    bare = {"distance": [], "travel_time": []}
    for occ, _ in picks:
        phi = seed_phi3d(occ, raster.sd, g)
        t0 = time.perf_counter()
        skfmm.distance(phi, dx=g.spacing)
        bare["distance"].append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        skfmm.travel_time(np.ma.MaskedArray(phi_goal, mask=occ), np.ones(g.shape),
                          dx=g.spacing)
        bare["travel_time"].append((time.perf_counter() - t0) * 1e3)
    upd = {k: summary(v) for k, v in modes.items()}
    bare_ms = {k: round(float(np.median(v)), 1) for k, v in bare.items()}
    return {
        "world": sc.name, "grid": list(g.shape), "nodes": g.size,
        "sim_time_s": round(sim.t, 2), "status": m.status, "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2), "scans": len(scans) - 1,
        "step_ms": summary(steps_ms), "update_ms": upd, "bare_ms": bare_ms,
        "update_over_bare": {k: round(upd["threaded"]["median"] / v, 3)
                             for k, v in bare_ms.items()},
        "sequential_over_bare": {k: round(upd["sequential"]["median"] / v, 3)
                                 for k, v in bare_ms.items()},
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


def world_bench(names: list[str]) -> list[dict]:
    out = []
    for name in names:
        sc = load_scenario(name)
        c0, w0 = time.process_time(), time.perf_counter()
        sim = make_simulation(sc)
        res = sim.run()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        m = res.metrics
        out.append({"world": name, "grid": list(sim.world.grid.shape), "status": m.status,
                    "collided": m.collided, "min_clearance": m.min_clearance,
                    "travel_time": m.travel_time, "wall_s": round(wall, 2),
                    "cpu_s": round(cpu, 2), "realtime_factor": round(m.travel_time / wall, 1),
                    "realtime_factor_cpu": round(m.travel_time / cpu, 1),
                    "step_ms": m.step_time_ms["median"],
                    "field_update_ms": m.field_update_ms["median"]})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--time", type=float, default=None, help="cut the large run here, s")
    ap.add_argument("--worlds", default=None, help="bundled 3D worlds (default: all)")
    ap.add_argument("--skip-grid", action="store_true", help="only the bundled worlds")
    args = ap.parse_args(argv)
    names = args.worlds.split(",") if args.worlds else bundled_names(depth=True)
    from planner.planners import _kernel3d

    t0 = time.perf_counter()
    _kernel3d.warm_up()  # numba loads the kernels once a process: not in the figures
    res = {"load_before": load(), "first_use_s": round(time.perf_counter() - t0, 2)}
    if not args.skip_grid:
        res["grid"] = grid_bench(args.time)
        res["load_after_grid"] = load()
    res["worlds"] = world_bench(names)
    res["load_after"] = load()
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"load average before: {res['load_before']}; the 3D kernels' first use in this "
          f"process (numba's cache): {res['first_use_s']} s")
    if "grid" in res:
        gr = res["grid"]
        print(f"{gr['world']} {gr['grid']} ({gr['nodes']:,} nodes): {gr['status']} at "
              f"{gr['sim_time_s']} s, {gr['scans']} scans replayed")
        print(f"  MPC step (search, no field update): median {gr['step_ms']['median']} ms, "
              f"p95 {gr['step_ms']['p95']} ms   [target median <= 0.5 ms]")
        for k, v in gr["update_ms"].items():
            print(f"  field update {k:>10}: median {v['median']} ms, p95 {v['p95']} ms")
        print(f"  bare full-grid scikit-fmm: distance {gr['bare_ms']['distance']} ms, "
              f"travel_time {gr['bare_ms']['travel_time']} ms")
        print(f"  update / bare: {gr['update_over_bare']} (sequential "
              f"{gr['sequential_over_bare']})   [target <= 0.5]")
        print(f"  peak RSS {gr['peak_rss_mb']} MB   [target <= 2048]; load after: "
              f"{res['load_after_grid']}")
    for w in res["worlds"]:
        print(f"{w['world']} {w['grid']}: {w['status']}, collided {w['collided']}, clearance "
              f"{w['min_clearance']} m, {w['travel_time']} s simulated in {w['wall_s']} s "
              f"({w['realtime_factor']}x real time; {w['realtime_factor_cpu']}x by CPU), step "
              f"{w['step_ms']} ms, field update {w['field_update_ms']} ms   [target >= 20x]")
    print(f"load average after: {res['load_after']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
