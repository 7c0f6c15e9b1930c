"""The `crossing` generator: seeded, valid, and its movers really cross the route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.contract.scenario import dumps_scenario
from planner.world.geometry import moving_obstacles, static_union
from planner.worlds.generate import NOMINAL_SPEED, GenerateError, generate, has_path


def test_crossing_is_deterministic_per_seed_and_differs_between_seeds():
    a, b = generate("crossing", 3), generate("crossing", 3)
    assert dumps_scenario(a) == dumps_scenario(b)
    assert dumps_scenario(generate("crossing", 4)) != dumps_scenario(a)


@pytest.mark.parametrize("seed", range(8))
def test_each_mover_hits_a_vehicle_that_ignores_it(seed):
    sc = generate("crossing", seed)
    assert has_path(sc) and sc.sensing.mode == "local"
    movers = moving_obstacles(sc)
    assert 2 <= len(movers) <= 4
    s0 = np.array([sc.start.x, sc.start.y])
    g = np.array([sc.goal.x, sc.goal.y])
    length = float(np.linalg.norm(g - s0))
    unit = (g - s0) / length
    v = NOMINAL_SPEED
    for m, cross in zip(movers, sc.metadata["crossings"], strict=True):
        s_hit = cross["s"]
        t_hit = s_hit / v + v / 2  # the ignoring vehicle: rest to v at 1 m/s^2, then v
        px, py = s0 + s_hit * unit
        assert m.signed_distance(px, py, t_hit) < -1.0  # well inside the disc
        # and the mover really crosses: on one side of the route at t = 0, the other later
        rel = [np.array(m.circle[:2]) + np.array(m.velocity) * t - s0 for t in (0.0, 2 * t_hit)]
        side = [unit[0] * r[1] - unit[1] * r[0] for r in rel]
        assert side[0] * side[1] < 0
    # the straight route clears the static clutter by 2 m: only the movers threaten it
    static = static_union(sc)
    xs = np.linspace(0, length, 400)
    pts = s0 + xs[:, None] * unit
    assert static.signed_distance(pts[:, 0], pts[:, 1]).min() >= 2.0 - 1e-6


def test_crossing_counts_and_options():
    counts = {len(moving_obstacles(generate("crossing", s))) for s in range(12)}
    assert counts <= {2, 3, 4} and len(counts) >= 2
    assert len(moving_obstacles(generate("crossing", 1, movers=3))) == 3
    with pytest.raises(GenerateError, match="--movers"):
        generate("crossing", 1, movers=0)
    assert math.isclose(generate("crossing", 2, size=80.0).map.width, 80.0)
