"""Fixtures shared by the whole suite; the helpers behind them live in tests/helpers/."""

from __future__ import annotations

import pytest

from planner.contract.scenario import Scenario, load_scenario, parse_scenario
from planner.sim.simulation import run
from tests.helpers.rest import client, data_dir, server_factory, settings  # noqa: F401
from tests.helpers.worlds import WALLS, open_map, small


@pytest.fixture(scope="session")
def bundled_runs():
    """Each bundled scenario run once with its defaults (shared by several tests)."""
    names = ["convergence", "narrow-waterway", "moving-obstacles", "coastal"]
    return {n: run(load_scenario(n)) for n in names}


@pytest.fixture
def scenario_from():
    return lambda **kw: parse_scenario(open_map(**kw))


@pytest.fixture
def open_world() -> Scenario:
    return small([])


@pytest.fixture
def walled_world() -> Scenario:
    return small(WALLS, mode="local")
