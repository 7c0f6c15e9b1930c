"""Small, coarse worlds so the comparison tests stay quick (resolution 1 m, 40 m maps)."""

from __future__ import annotations

import pytest

from planner.scenario import Scenario, parse_scenario


def small(obstacles: list, mode: str = "global", start=(3.0, 3.0), goal=(36.0, 33.0),
          size: float = 40.0, res: float = 1.0, max_time: float = 120.0, **extra) -> Scenario:
    return parse_scenario({
        "format": 1, "name": "small", "map": {"width": size, "height": size, "resolution": res},
        "start": {"x": start[0], "y": start[1], "heading": 0.7},
        "goal": {"x": goal[0], "y": goal[1], "tolerance": 1.0},
        "obstacles": obstacles, "sensing": {"mode": mode, "sonar_range": 15.0},
        "simulation": {"dt": 0.01, "max_time": max_time, "seed": 0}, **extra,
    })


WALLS = [
    {"kind": "polygon", "points": [[0, 12], [22, 12], [22, 14], [0, 14]]},
    {"kind": "polygon", "points": [[26, 12], [40, 12], [40, 14], [26, 14]]},
    {"kind": "circle", "center": [20, 25], "radius": 3.0},
]


@pytest.fixture
def open_world() -> Scenario:
    return small([])


@pytest.fixture
def walled_world() -> Scenario:
    return small(WALLS, mode="local")
