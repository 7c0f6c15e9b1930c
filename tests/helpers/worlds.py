"""Small worlds the tests build and modify: an open 40 m map as a dict (`open_map`) and
coarse 1 m worlds for the comparison planners (`small`, with `WALLS`)."""

from __future__ import annotations

from planner.contract.scenario import Scenario, parse_scenario


def open_map(**changes) -> dict:
    """A small obstacle-free scenario as a dict, for tests to modify."""
    base = {
        "format": 1,
        "name": "test",
        "map": {"width": 40.0, "height": 40.0, "resolution": 0.5},
        "start": {"x": 5.0, "y": 5.0, "heading": 0.0},
        "goal": {"x": 35.0, "y": 30.0, "tolerance": 1.0},
        "obstacles": [],
        "sensing": {"mode": "global"},
        "simulation": {"max_time": 120.0},
    }
    base.update(changes)
    return base


def small(obstacles: list, mode: str = "global", start=(3.0, 3.0), goal=(36.0, 33.0),
          size: float = 40.0, res: float = 1.0, max_time: float = 120.0, **extra) -> Scenario:
    """Small, coarse worlds so the comparison tests stay quick (1 m cells, 40 m maps)."""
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
