"""Benchmark of the planner core (run on demand, not in the test suite).

    python bench/bench_core.py [--json] [--scenarios A,B] [--large islands|FILE] [--large-time 60]
                               [--param NAME=VALUE ...] [--versus NAME=VALUE ...]

One run of each bundled scenario (the defaults: compiled kernel, incremental h), and on
the same run:
  1. step_ms: the planner step (median, p95) over steps without a field update, and
     field_update_ms over the steps with one;
  2. bare_fmm_ms: the two bare full-grid scikit-fmm calls (T_C's travel_time and h's
     narrow-band distance) on the known map of each of those updates, timed after the
     run; field_update / bare is our update's cost as a share of those calls;
  3. realtime_factor: simulated time over the run's own wall time (and over its CPU time,
     `realtime_factor_cpu`, which the machine's load inflates less); the run split into
     `update_fields_ms` (the planner's field updates, every call) and `rest_ms` (planner
     step, sonar, tracker and dynamics, clearance, records: everything else), with
     `realtime_factor_without_fields`, what the run would reach if fields were free.
Then ratios measured interleaved in one process (load-independent): the compiled
kernel against the numpy reference on the same observations, the incremental h against
the full recompute on the same scan sequence; the kernel's first-use compile cost with
a cold and a warm numba cache (fresh processes); optionally a 1,001 x 1,001 world with
local sonar (`--large islands` generates a 500 m archipelago; `--large FILE` runs a
scenario file), cut at `--large-time` simulated seconds. `--param` sets a planner
parameter in every run; `--versus` runs each world again right after with these
parameters on top (e.g. `--versus arrival_lazy=off`: eager T_C against the default) and
reports both and the wall-time ratio, measured under the same load.
`--json` prints one JSON object with every figure on the last line.
Targets (issue 11, 2 cores): step median <= 0.2 ms, p95 <= 0.5 ms; field update <= 0.5x
bare scikit-fmm; every bundled scenario >= 200x real time; the 1,001 x 1,001 world
>= 20x real time with field update median <= 100 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np
import skfmm

from planner.contract.scenario import Scenario, bundled_names, load_scenario
from planner.fields.arrival_time import arrival_time
from planner.fields.barrier import fmm_static_barrier, max_distance
from planner.fields.incremental import IncrementalBarrier
from planner.fields.incremental_tc import IncrementalArrival
from planner.planners.base import Observation
from planner.sim.simulation import Simulation
from planner.world.grid import seed_phi


def summary(ms: list[float]) -> dict[str, float]:
    if not ms:
        return {"median": 0.0, "p95": 0.0}
    return {"median": round(float(np.median(ms)), 4),
            "p95": round(float(np.percentile(ms, 95)), 4)}


def bare_fmm_ms(pl, occ: np.ndarray, sd: np.ndarray) -> float:
    """The bare full-grid scikit-fmm calls of one field update, ms."""
    g = pl.grid
    phi = seed_phi(occ, sd, g.res)
    d_clip = pl.params.d_clip or pl.params.alpha_clip * max_distance(phi, g.res)
    t = time.perf_counter()
    skfmm.travel_time(np.ma.MaskedArray(pl.fields.phi_goal, occ), np.ones(g.shape), dx=g.res,
                      order=pl.params.fmm_order)
    skfmm.distance(phi, dx=g.res, narrow=d_clip)
    return (time.perf_counter() - t) * 1e3


def unpack(bits: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    return np.unpackbits(bits, count=shape[0] * shape[1]).reshape(shape).astype(bool)


REFERENCE = {"kernel": "numpy", "incremental_fields": False}  # the paths before issue 11


def one_run(scenario: Scenario, max_time: float | None = None,
            params: dict | None = None) -> dict:
    """Run to the end (or `max_time` s simulated); figures from this one run."""
    sim = Simulation(scenario, params=params)
    steps, updates, maps, obs = [], [], [], []
    fields_ms = 0.0
    c0 = time.process_time()
    t0 = time.perf_counter()
    c0 = time.process_time()  # CPU time: what load inflates less than wall time
    k = 0
    while not sim.done and (max_time is None or sim.t < max_time):
        o = None
        if k % 3 == 0 and len(obs) < 300:  # observations for the kernel comparison
            s = sim.state
            o = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                            list(sim.sonar.tracked), *sim.command)
        rec = sim.step()
        k += 1
        fields_ms += rec.decision.field_ms
        if rec.decision.field_updated:
            updates.append(rec.planner_ms)
            maps.append(np.packbits(sim.sonar.known.occ))  # 1 bit a node
        else:
            steps.append(rec.planner_ms)
            if o is not None:
                obs.append(o)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    pl = sim.planner
    shape = pl.grid.shape
    known = [unpack(m, shape) for m in maps[:60]]
    bare = [bare_fmm_ms(pl, occ, sim.world.raster.sd) for occ in known if occ.any()]
    fu, bm = summary(updates), summary(bare)
    return {
        "grid": list(shape), "status": sim.status, "sim_time_s": round(sim.t, 2),
        "wall_s": round(wall, 3), "realtime_factor": round(sim.t / wall, 1),
        "cpu_s": round(cpu, 3), "realtime_factor_cpu": round(sim.t / cpu, 1),
        "update_fields_ms": round(fields_ms, 1), "rest_ms": round(wall * 1e3 - fields_ms, 1),
        "realtime_factor_without_fields": round(sim.t / max(wall - fields_ms / 1e3, 1e-9), 1),
        "steps": len(steps) + len(updates), "step_ms": summary(steps),
        "field_updates": len(updates), "field_update_ms": fu,
        "bare_fmm_ms": bm, "update_over_bare": round(fu["median"] / bm["median"], 3)
        if bm["median"] else None,
        "_sim": sim, "_obs": obs, "_maps": maps,
    }


def kernel_ratio(run: dict) -> dict:
    """The compiled kernel against the numpy reference on the run's observations,
    interleaved (the sampled search only; fields fixed at the run's end)."""
    pl = run["_sim"].planner
    params = pl.params
    modes = ((replace(params, kernel="numba"), []), (replace(params, kernel="numpy"), []))
    for o in run["_obs"]:
        box = pl.box(o)
        for p, out in modes:
            pl.params = p
            t = time.perf_counter()
            pl.sampled(o, box)
            out.append((time.perf_counter() - t) * 1e3)
    pl.params = params
    comp, ref = modes[0][1], modes[1][1]
    a, b = float(np.median(comp)), float(np.median(ref))
    return {"compiled_ms": round(a, 4), "numpy_ms": round(b, 4), "speedup": round(b / a, 1),
            "observations": len(comp)}


def incremental_ratio(run: dict) -> dict:
    """The incremental fields against their full recompute on the run's scan sequence,
    interleaved: h (IncrementalBarrier vs fmm_static_barrier) and T_C
    (IncrementalArrival vs arrival_time)."""
    sim = run["_sim"]
    g = sim.planner.grid
    p = sim.planner.params
    sd = sim.world.raster.sd
    shape = g.shape
    pl = sim.planner
    inc = IncrementalBarrier(g, p.alpha_clip, p.d_clip)
    inc_tc = IncrementalArrival(g, pl.world.goal, pl.fields.phi_goal, p.fmm_order)
    ti, tf, ci, cf, worst, worst_tc = [], [], [], [], 0.0, 0.0
    for m in run["_maps"]:
        occ = unpack(m, shape)
        t = time.perf_counter()
        a = inc.update(occ, sd)
        ti.append((time.perf_counter() - t) * 1e3)
        t = time.perf_counter()
        b = fmm_static_barrier(seed_phi(occ, sd, g.res), g, p.alpha_clip, p.d_clip)
        tf.append((time.perf_counter() - t) * 1e3)
        worst = max(worst, float(np.abs(a.h - b.h).max()))
        t = time.perf_counter()
        a = inc_tc.update(occ)
        ci.append((time.perf_counter() - t) * 1e3)
        t = time.perf_counter()
        b = arrival_time(occ, g, pl.world.goal, pl.fields.phi_goal, p.fmm_order)
        cf.append((time.perf_counter() - t) * 1e3)
        reach = b.T < b.unreachable_value
        if reach.any():
            rel = np.abs(a.T - b.T)[reach] / np.maximum(b.T[reach], g.res)
            worst_tc = max(worst_tc, float(rel.max()))
    h_i, h_f, t_i, t_f = (float(np.median(x)) for x in (ti, tf, ci, cf))
    return {"incremental_h_ms": round(h_i, 3), "full_h_ms": round(h_f, 3),
            "h_speedup": round(h_f / h_i, 2), "max_abs_h_difference": worst,
            "incremental_tc_ms": round(t_i, 3), "full_tc_ms": round(t_f, 3),
            "tc_speedup": round(t_f / t_i, 2), "max_rel_tc_difference": worst_tc,
            "scans": len(ti)}


def compile_cost() -> dict:
    """The kernels' first use in a fresh process, cold numba cache then warm: importing
    numba (with the kernel module), then the first sampled search and T_C re-march."""
    code = ("import time, numpy as np, scipy.ndimage; from planner.contract.scenario import "
            "load_scenario; from planner.sim.simulation import Simulation; "
            "sim = Simulation(load_scenario('convergence')); "
            "t = time.perf_counter(); import planner.planners._kernel, "
            "planner.fields._fmm_kernel as F; a = time.perf_counter() - t; "
            "t = time.perf_counter(); sim.step(); "
            "F.remarch(np.zeros(4), np.zeros(4, np.bool_), np.array([0]), 2, 2, 1.0, True); "
            "print(a, time.perf_counter() - t)")
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold_cache", "warm_cache"):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True, timeout=900)
            imp, first = (float(v) for v in r.stdout.split()[-2:])
            out[label] = {"import_s": round(imp, 3), "first_step_s": round(first, 3)}
    return out


def large_world(spec: str) -> Scenario:
    if spec == "islands":
        from planner.worlds.generate import generate

        return generate("islands", 7, size=500.0, sensing="local", count=400)
    return load_scenario(spec)


def parse_assignments(ap: argparse.ArgumentParser, flag: str, items: list[str]) -> dict:
    """NAME=VALUE pairs (a JSON value, else the string) into a dict; a bad one: exit 2."""
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name:
            ap.error(f"{flag}: expected NAME=VALUE, got {item!r}")
        try:
            out[name] = json.loads(value)
        except ValueError:
            out[name] = value
    return out


VERSUS_KEYS = ("status", "sim_time_s", "wall_s", "realtime_factor", "cpu_s",
               "realtime_factor_cpu", "update_fields_ms", "rest_ms", "step_ms",
               "field_updates", "field_update_ms")


def versus_run(scenario: Scenario, max_time: float | None, params: dict, base: dict
               ) -> dict:
    """The same world again with `params`, right after `base`; its figures and the ratios."""
    v = one_run(scenario, max_time, params=params)
    out = {"params": params, **{k: v[k] for k in VERSUS_KEYS}}
    out["wall_ratio"] = round(v["wall_s"] / base["wall_s"], 3)
    out["cpu_ratio"] = round(v["cpu_s"] / base["cpu_s"], 3)
    print(f"{'':17s} versus {params}: {v['realtime_factor']:.1f}x real time "
          f"({v['realtime_factor_cpu']:.1f}x by CPU), field update median "
          f"{v['field_update_ms']['median']:.2f} ms; wall {out['wall_ratio']}x, CPU "
          f"{out['cpu_ratio']}x the first run", flush=True)
    return out


def public(run: dict) -> dict:
    return {k: v for k, v in run.items() if not k.startswith("_")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--large", metavar="islands|FILE", help="also a 1,001 x 1,001 world")
    ap.add_argument("--large-time", type=float, default=60.0,
                    help="simulated seconds of the large world (default 60)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-cost runs")
    ap.add_argument("--scenarios", metavar="A,B,...",
                    help="only these bundled scenarios (default: every one)")
    ap.add_argument("--reference", action="store_true",
                    help="also run each scenario on the numpy kernel with full field "
                         "recomputes, right after the default run (the speed-up, one load)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a planner parameter for every run (repeatable)")
    ap.add_argument("--versus", action="append", default=[], metavar="NAME=VALUE",
                    help="run each world again right after with these parameters on top "
                         "of --param (repeatable)")
    args = ap.parse_args()
    params = parse_assignments(ap, "--param", args.param)
    versus = {**params, **parse_assignments(ap, "--versus", args.versus)} if args.versus else None
    out: dict = {"load_average": [round(x, 2) for x in os.getloadavg()],
                 "cpus": os.cpu_count(), "scenarios": {}}
    runs = {}
    # warm-up: scipy's import and the kernels' cache load happen once per process, not
    # in the first scenario's figures (the first-use cost is measured on its own below)
    Simulation(load_scenario("narrow-waterway")).run()
    names = args.scenarios.split(",") if args.scenarios else bundled_names(depth=False)
    unknown = sorted(set(names) - set(bundled_names()))
    if unknown:
        ap.error(f"--scenarios: not bundled: {', '.join(unknown)}")
    for name in names:
        r = one_run(load_scenario(name), params=params)
        runs[name] = r
        out["scenarios"][name] = public(r)
        if versus is not None:
            out["scenarios"][name]["versus"] = versus_run(load_scenario(name), None, versus, r)
        print(f"{name:17s} {r['status']:8s} step {r['step_ms']['median']:.3f} / "
              f"{r['step_ms']['p95']:.3f} ms   field update {r['field_update_ms']['median']:7.2f}"
              f" ms (bare fmm {r['bare_fmm_ms']['median']:7.2f} ms, {r['field_updates']} "
              f"updates)   {r['realtime_factor']:7.1f}x real time ({r['realtime_factor_cpu']:.1f}x"
              f" by CPU; fields {r['update_fields_ms']:.0f} ms, the rest {r['rest_ms']:.0f} ms)",
              flush=True)
        if args.reference:
            ref = one_run(load_scenario(name), params=REFERENCE)
            same = ref["status"] == r["status"]
            out["scenarios"][name]["reference"] = {
                k: ref[k] for k in ("status", "wall_s", "realtime_factor", "step_ms",
                                    "field_update_ms")}
            out["scenarios"][name]["speedup_vs_reference"] = round(ref["wall_s"] / r["wall_s"], 2)
            print(f"{'':17s} reference (numpy, full fields): {ref['realtime_factor']:7.1f}x real "
                  f"time, step {ref['step_ms']['median']:.3f} ms, field update "
                  f"{ref['field_update_ms']['median']:.2f} ms; speed-up "
                  f"{ref['wall_s'] / r['wall_s']:.2f}x{'' if same else ' (other outcome)'}",
                  flush=True)
    local = [n for n in runs if runs[n]["field_updates"] > 1]
    ref_run = runs.get("narrow-waterway") or next(iter(runs.values()))
    out["kernel_vs_numpy"] = kernel_ratio(ref_run)
    print("compiled kernel vs numpy:", out["kernel_vs_numpy"], flush=True)
    out["incremental_vs_full"] = {n: incremental_ratio(runs[n]) for n in local}
    print("incremental vs full fields:", out["incremental_vs_full"], flush=True)
    if not args.no_compile:
        out["kernel_compile"] = compile_cost()
        print("kernel first use:", out["kernel_compile"], flush=True)
    if args.large:
        r = one_run(large_world(args.large), args.large_time, params=params)
        out["large"] = {"world": args.large, **public(r)}
        if versus is not None:
            out["large"]["versus"] = versus_run(large_world(args.large), args.large_time,
                                                versus, r)
        print("large world:", out["large"], flush=True)
    out["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
