"""MPC-DC's circle field: the every-circle minimum at every node (the code before the
band) against the banded numpy loop and the compiled loop, on the narrow waterway's
known map after 300 planner steps, with 2 m tiles (the default) and 1-cell tiles.

    python bench/bench_dc_field.py [--repeats 5]

Prints the median wall and CPU (time.process_time) per field of each variant and the
ratios within this run, and checks that the three give the same h = clip(d / d_clip).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from planner.contract.scenario import load_scenario
from planner.fields.barrier import max_distance
from planner.planners.dc import circle_distance
from planner.sim.simulation import Simulation
from planner.world.grid import seed_phi


def _time(fn, repeats: int) -> tuple[float, float, np.ndarray]:
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc = load_scenario("narrow-waterway")
    for tile in (2.0, 0.5):
        sim = Simulation(sc, "mpc-dc", {"tile": tile})
        for _ in range(300):
            sim.step()
        pl, g = sim.planner, sim.planner.grid
        known = sim.sonar.known
        band = pl.params.alpha_clip * max_distance(seed_phi(known.occ, known.raster.sd, g.res),
                                                   g.res)
        circle_distance(pl.circles[:1], g, band, compiled=True)  # load the compiled loop
        c = pl.circles
        res = {name: _time(lambda kw=kw, c=c, g=g: circle_distance(c, g, **kw), args.repeats)
               for name, kw in (("every circle", {}), ("band, numpy", {"band": band}),
                                ("band, compiled", {"band": band, "compiled": True}))}
        h = {k: np.clip(v[2] / band, -1, 1) for k, v in res.items()}
        same = all(np.array_equal(h["every circle"], x) for x in h.values())
        print(f"tile {tile:g} m: {len(pl.circles)} circles, grid {g.shape}, d_clip "
              f"{band:.2f} m, same h: {same}")
        base = res["every circle"]
        for k, (w, c, _) in res.items():
            print(f"  {k:15s} wall {w * 1e3:8.2f} ms  cpu {c * 1e3:8.2f} ms  "
                  f"x{base[0] / w:6.1f} wall  x{base[1] / max(c, 1e-9):6.1f} cpu")


if __name__ == "__main__":
    main()
