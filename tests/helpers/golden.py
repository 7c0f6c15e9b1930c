"""Digests of 2D runs that must stay the same to the bit: every bundled 2D world with
MPC-FMCBF and a few with the other planners. `python -m tests.helpers.golden` rewrites
tests/golden/trajectories.json; do that only for a change meant to move a trajectory, and
say so in its commit."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from planner.contract.scenario import load_scenario
from planner.sim.simulation import RunResult, run

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "trajectories.json"
CASES = [("convergence", "mpc-fmcbf"), ("narrow-waterway", "mpc-fmcbf"),
         ("moving-obstacles", "mpc-fmcbf"), ("coastal", "mpc-fmcbf"),
         ("archipelago-500m", "mpc-fmcbf"),
         ("moving-obstacles", "mpc-apfcbf"), ("moving-obstacles", "mpc-dc"),
         ("narrow-waterway", "mpc-apfcbf"), ("narrow-waterway", "mpc-dc"),
         ("coastal", "astar"), ("coastal", "fmm")]


def digest(result: RunResult) -> dict:
    """The trajectory's sha256 (t, x, y, heading, u, r as float64) and a few metrics."""
    h = hashlib.sha256()
    for k in ("t", "x", "y", "heading", "u", "r"):
        h.update(np.asarray(getattr(result.trajectory, k), dtype=np.float64).tobytes())
    m = result.metrics
    return {"sha256": h.hexdigest(), "steps": m.steps, "min_clearance": m.min_clearance,
            "travel_time": m.travel_time}


def compute(name: str, planner: str) -> dict:
    return digest(run(load_scenario(name), planner))


if __name__ == "__main__":
    out = {f"{n}/{p}": compute(n, p) for n, p in CASES}
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} ({len(out)} runs)", file=sys.stderr)
