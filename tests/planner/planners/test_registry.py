"""The planner registry and the typed optional capabilities: a registered planner (also
one from another package's entry point) is accepted in a file and kept when saved."""

from __future__ import annotations

import dataclasses
import importlib.metadata

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, dumps_scenario, loads_scenario, parse_scenario
from planner.planners import base
from planner.planners.base import (
    Decision,
    HasFields,
    HasStats,
    Inspectable,
    WorldSpec,
    make_planner,
    register,
)
from planner.sim.run import RunTask, run_to_end
from tests.helpers.worlds import open_map


@dataclasses.dataclass(frozen=True)
class StraightParams:
    dt: float = 0.1
    u: float = 1.0


class Straight:
    """Heads for the goal at constant speed, ignoring everything (a plug-in planner)."""

    name = "test-straight"
    Params = StraightParams

    def __init__(self, params: StraightParams, world: WorldSpec):
        self.params, self.world = params, world

    def step(self, obs) -> Decision:
        gx, gy = self.world.goal
        err = np.arctan2(gy - obs.y, gx - obs.x) - obs.psi
        r = float(np.clip(np.arctan2(np.sin(err), np.cos(err)), -0.3, 0.3))
        return Decision(self.params.u, r, np.array([[obs.x, obs.y, obs.psi]]), "none", "ok")


@pytest.fixture
def plugin():
    register(Straight)
    yield Straight
    base.REGISTRY.pop(Straight.name, None)


def test_a_registered_planner_is_accepted_in_a_file_and_kept_when_saved(plugin):
    sc = parse_scenario(open_map(planner={"name": "test-straight", "params": {"u": 1.5}}))
    again = loads_scenario(dumps_scenario(sc))
    assert again.planner.name == "test-straight" and again.planner.params == {"u": 1.5}
    row = run_to_end(RunTask(dumps_scenario(sc)))
    assert row["planner"] == "test-straight" and row["status"] == "reached"


def test_an_unregistered_planner_is_refused_naming_the_field():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(open_map(planner={"name": "test-straight"}))
    assert err.value.errors[0].startswith("planner.name: unknown planner 'test-straight'")


def test_the_schema_lists_the_registered_planners(plugin):
    from planner.contract.scenario import json_schema

    enum = json_schema()["$defs"]["PlannerSpec"]["properties"]["name"]["enum"]
    assert "test-straight" in enum and "mpc-fmcbf" in enum


def test_a_plain_dataclass_plugin_is_checked_and_typed_from_its_annotations(plugin):
    """A third-party planner's plain frozen dataclass keeps working: its annotations are
    checked strictly and typed in the schema, like the built-in planners' models."""
    from planner.contract.scenario import json_schema

    with pytest.raises(ScenarioError) as err:
        parse_scenario(open_map(planner={"name": "test-straight", "params": {"u": "1.5"}}))
    assert err.value.errors[0].startswith("planner.params.u: Input should be a valid number")
    sc = parse_scenario(open_map(planner={"name": "test-straight", "params": {"u": 2}}))
    assert make_planner("test-straight", sc.planner.params,
                        WorldSpec(None, (0, 0), 1.0, 1.0, 1.0)).params == StraightParams(u=2.0)
    branch = next(b for b in json_schema()["$defs"]["PlannerSpec"]["oneOf"]
                  if b["properties"]["name"]["const"] == "test-straight")
    u = branch["properties"]["params"]["properties"]["u"]
    assert (u["type"], u["default"]) == ("number", 1.0)


def test_planners_of_an_entry_point_are_registered(monkeypatch):
    ep = importlib.metadata.EntryPoint("straight", f"{__name__}:Straight", base.ENTRY_POINTS)
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [ep] if group == base.ENTRY_POINTS else [])
    try:
        base._load_builtin.__wrapped__()
        assert "test-straight" in base.REGISTRY
    finally:
        base.REGISTRY.pop("test-straight", None)


def test_a_planner_without_a_step_length_is_refused_at_registration():
    @dataclasses.dataclass(frozen=True)
    class NoDt:
        u: float = 1.0

    class Bad(Straight):
        name = "test-bad"
        Params = NoDt

    with pytest.raises(TypeError, match="dt"):
        register(Bad)
    assert "test-bad" not in base.REGISTRY


@pytest.mark.parametrize(("name", "fields", "inspect", "stats"), [
    ("mpc-fmcbf", True, True, True), ("mpc-dc", True, True, True),
    ("astar", False, False, True), ("qlearning", False, False, True),
])
def test_capabilities_are_typed_protocols(name, fields, inspect, stats):
    from planner.sim.simulation import World

    sc = parse_scenario(open_map())
    w = World.build(sc)
    pl = make_planner(name, {}, WorldSpec(w.grid, (35.0, 30.0), 1.0, 40.0, 40.0))
    assert (isinstance(pl, HasFields), isinstance(pl, Inspectable),
            isinstance(pl, HasStats)) == (fields, inspect, stats)
