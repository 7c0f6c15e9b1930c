"""Benchmark of the barrier h's field update alone (run on demand, not in the test suite).

    python bench/bench_h.py [--scenarios narrow-waterway,archipelago-500m] [--time 120]
                            [--reps 3] [--json]

Per scenario: one run (cut at `--time` simulated seconds) records the known map at
every field update; that scan sequence is then replayed `--reps` times through a fresh
`IncrementalBarrier`, so h's cost is measured without T_C, the MPC or the simulator
around it. Per re-marched update (full recomputes left out): the median and mean of
CPU time (time.process_time, which the machine's load inflates less) and of wall time,
each the median over the repetitions; and per such update the mean CPU time of the parts:
the re-march (`fields/_distance_kernel.remarch`), max(d) (`_lower_max`, which calls
`fields/_max_kernel`) and the rest (finding the new nodes, phi, h's copy). A digest
of every update's h and d_clip shows that repetitions (and builds) agree to the bit.
`--json` prints one JSON object with every figure on the last line.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time

import numpy as np

import planner.fields._distance_kernel as distance_kernel
import planner.fields.incremental as incremental
from planner.contract.scenario import load_scenario
from planner.sim.simulation import Simulation


def scan_sequence(name: str, max_time: float) -> tuple[Simulation, list[np.ndarray]]:
    """The known map at every field update of one run (packed bits)."""
    sim = Simulation(load_scenario(name))
    maps = []
    while not sim.done and sim.t < max_time:
        if sim.step().decision.field_updated:
            maps.append(np.packbits(sim.sonar.known.occ.ravel()))
    return sim, maps


class _Parts:
    """CPU seconds spent in the wrapped functions, by name."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}

    def wrap(self, module, name: str) -> None:
        f = getattr(module, name)

        def timed(*args):
            t = time.process_time()
            try:
                return f(*args)
            finally:
                self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - t

        setattr(module, name, timed)


def replay(sim: Simulation, maps: list[np.ndarray], reps: int) -> dict:
    pl = sim.planner
    shape = pl.grid.shape
    sd = sim.world.raster.sd
    occs = [np.unpackbits(m, count=shape[0] * shape[1]).reshape(shape).astype(bool)
            for m in maps]
    parts = _Parts()
    parts.wrap(distance_kernel, "remarch")  # update() imports it at each call
    parts.wrap(incremental, "_lower_max")
    cpu, wall, digests, share = [], [], set(), []
    for _ in range(reps + 1):  # the first repetition warms numba's caches and scipy
        inc = incremental.IncrementalBarrier(pl.grid, pl.params.alpha_clip, pl.params.d_clip)
        parts.cpu.clear()
        c_run, w_run, digest, window = [], [], hashlib.sha1(), []
        for occ in occs:
            c, w = time.process_time(), time.perf_counter()
            field = inc.update(occ, sd)
            c_run.append(time.process_time() - c)
            w_run.append(time.perf_counter() - w)
            window.append(inc.last_mode == "window")
            digest.update(field.h.tobytes())
            digest.update(np.float64(field.d_clip).tobytes())
        cpu.append(np.array(c_run)[window])
        wall.append(np.array(w_run)[window])
        share.append(dict(parts.cpu))
        digests.add(digest.hexdigest()[:12])
    cpu_ms = np.median(np.array(cpu[1:]), axis=0) * 1e3
    wall_ms = np.median(np.array(wall[1:]), axis=0) * 1e3
    n = len(cpu_ms)  # the re-march and max(d) run only in these updates
    per = {k: float(np.median([s.get(k, 0.0) for s in share[1:]])) * 1e3 / max(n, 1)
           for k in ("remarch", "_lower_max")}
    total = float(np.median([c.sum() for c in cpu[1:]])) * 1e3 / max(n, 1)
    return {"updates": len(occs), "remarched_updates": n, "grid": list(shape),
            "cpu_ms": {"median": round(float(np.median(cpu_ms)), 3),
                       "mean": round(float(cpu_ms.mean()), 3)},
            "wall_ms": {"median": round(float(np.median(wall_ms)), 3),
                        "mean": round(float(wall_ms.mean()), 3)},
            "parts_cpu_ms_mean": {"remarch": round(per["remarch"], 3),
                                  "max_distance": round(per["_lower_max"], 3),
                                  "rest": round(total - per["remarch"] - per["_lower_max"], 3)},
            "digest": sorted(digests)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="narrow-waterway,archipelago-500m")
    ap.add_argument("--time", type=float, default=120.0, help="simulated seconds per run")
    ap.add_argument("--reps", type=int, default=3, help="replays timed per scenario")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    args = ap.parse_args()
    out = {"load_average_start": [round(x, 2) for x in os.getloadavg()]}
    for name in args.scenarios.split(","):
        sim, maps = scan_sequence(name, args.time)
        out[name] = replay(sim, maps, max(args.reps, 1))
        print(name, out[name], flush=True)
    out["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
