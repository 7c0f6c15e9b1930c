"""The 2D live view refuses a 3D world by name until the 3D view exists (issue 22)."""

import pytest

from planner.contract.scenario import ScenarioError, load_scenario
from server.session import world_edit as we
from server.session.session import Session


def test_a_3d_world_is_refused_by_the_2d_live_view_naming_map_depth():
    limits = Session(load_scenario("convergence")).limits
    assert we.cost_errors(load_scenario("convergence"), limits) == []
    assert we.cost_errors(load_scenario("seamount"), limits)[0].startswith("map.depth:")
    s = Session(load_scenario("convergence"))
    with pytest.raises(ScenarioError, match="map.depth: a 3D world"):
        s.world.load_bundled("seamount")
    assert s.world.scenario.name == "convergence"  # the world kept
