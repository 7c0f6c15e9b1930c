import pytest

from planner.scenario import load_scenario, parse_scenario
from planner.sim import run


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


@pytest.fixture(scope="session")
def bundled_runs():
    """Each bundled scenario run once with its defaults (shared by several tests)."""
    names = ["convergence", "narrow-waterway", "moving-obstacles", "coastal"]
    return {n: run(load_scenario(n)) for n in names}


@pytest.fixture
def scenario_from():
    return lambda **kw: parse_scenario(open_map(**kw))
