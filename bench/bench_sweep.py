"""Wall time of a 12-run sweep on 1 and on 2 worker processes, and the ratio.

    python bench/bench_sweep.py [--repeats 3]

The sweep: MPC-FMCBF on the generated islands world (seed 0, 60 m x 60 m, 0.5 m grid)
with 12 values of gamma, through the same `run_tasks` the `sweep` command uses. Each
configuration is repeated and the median is printed; the results of every repeat are
checked to be identical (only wall-clock fields may differ).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from planner.studies.compare import deterministic, run_tasks, sweep_tasks
from planner.worlds.generate import generate


def _burn(n: int = 5_000_000) -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i
    return time.perf_counter() - t0


def machine_parallelism() -> float:
    """Throughput of two pure-Python CPU burners in parallel relative to one (2.0 on
    two idle cores; less when other work shares the machine)."""
    from concurrent.futures import ProcessPoolExecutor

    one = _burn()
    with ProcessPoolExecutor(2) as pool:
        two = max(pool.map(_burn, [5_000_000] * 2))
    return 2 * one / two


GAMMAS = [0.02, 0.035, 0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.35, 0.5]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    tasks = sweep_tasks(generate("islands", 0), "mpc-fmcbf", {"gamma": GAMMAS})
    assert len(tasks) == 12
    times: dict[int, list[float]] = {1: [], 2: []}
    reference = None
    for _ in range(max(1, args.repeats)):
        for workers in (1, 2):
            t0 = time.perf_counter()
            rows = run_tasks(tasks, workers)
            times[workers].append(time.perf_counter() - t0)
            det = [deterministic(r) for r in rows]
            reference = reference or det
            assert det == reference, "a sweep's numbers changed with the worker count"
    m1, m2 = statistics.median(times[1]), statistics.median(times[2])
    print(f"12-run sweep (mpc-fmcbf, islands seed 0, 12 gammas), {os.cpu_count()} cores, "
          f"median of {len(times[1])}:")
    print(f"  1 worker : {m1:6.2f} s   (runs: {', '.join(f'{t:.2f}' for t in times[1])})")
    print(f"  2 workers: {m2:6.2f} s   (runs: {', '.join(f'{t:.2f}' for t in times[2])})")
    print(f"  ratio 1/2: {m1 / m2:6.2f}x")
    print(f"  machine check: 2 CPU burners in parallel give {machine_parallelism():.2f}x the "
          f"throughput of 1 (load average {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
