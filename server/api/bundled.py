"""The bundled scenarios, looked up by name only (never by path: a request must not be
able to make the server read its own files, and a file of the same name in the server's
working directory must not stand in for a bundled scenario)."""

from __future__ import annotations

from functools import lru_cache

from planner.contract.scenario import Scenario, bundled_names, load_scenario, scenario_dir


class UnknownScenario(LookupError):
    def __init__(self, name: str):
        self.name = name
        super().__init__(f"'{name}' is not a bundled scenario "
                         f"(bundled: {', '.join(bundled_names())})")


@lru_cache(maxsize=64)
def _load(name: str) -> Scenario:
    return load_scenario(scenario_dir() / f"{name}.json")  # the bundled file, by path


def bundled(name: str) -> Scenario:
    if name not in bundled_names():
        raise UnknownScenario(name)
    return _load(name)
