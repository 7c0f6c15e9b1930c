"""A 3D world in a live session (issue 22, point 5): it loads and plays with the 3D
simulation, its frame carries the heights the 3D view draws, its limits count every
layer, an edit restarts its runs paused, and the heights are edited by number."""

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, load_scenario
from planner.sim.simulation3d import Simulation3D
from server.session import edit3d
from server.session import world_edit as we
from server.session.session import Session, SessionLimits


def test_a_3d_world_loads_and_plays_its_frame_carrying_the_heights():
    s = Session(load_scenario("convergence"))
    try:
        s.world.load_bundled("seamount")
        assert isinstance(s.runs.main.sim, Simulation3D)
        for _ in range(4):
            s.runs.step_once()
        fr = s.frame()
        sim = s.runs.main.sim
        assert fr.main.k == 4 and fr.main.z == sim.depth_state.z
        assert np.array_equal(fr.main.trail_z, sim.trajectory.z)
        assert len(fr.main.predicted_z) == len(fr.main.predicted)
        assert fr.readouts["distance_to_goal"] == pytest.approx(sim.distance_to_goal())
        assert fr.readouts["z"] == sim.depth_state.z
        assert fr.main.sensing is None  # no noisy sonar in 3D
        # a 2D world's frame has none of it
        s.world.load_bundled("convergence")
        assert s.frame().main.z is None and s.frame().main.trail_z is None
    finally:
        s.close()


def test_the_live_limits_count_every_layer_of_a_3d_world():
    sc = load_scenario("seamount")  # 101 x 101 x 21
    assert we.grid_nodes(sc) == 101 * 101 * 21
    errs = we.cost_errors(sc, SessionLimits(max_grid_nodes=200_000))
    assert errs and errs[0].startswith("map: a 101 x 101 x 21 grid has 214221 nodes")
    assert we.cost_errors(sc, SessionLimits()) == []


def test_an_edit_of_a_started_3d_world_restarts_its_runs_paused():
    s = Session(load_scenario("seamount"), trusted=True)
    try:
        s.runs.step_once()
        s.runs.step_once()
        s.world.edit(edit3d.set_height, 1, -16.0, -12.0)
        fr = s.frame()
        assert fr.main.k == 0 and not fr.playing
        o = fr.scenario.obstacles[1]
        assert (o.z_min, o.z_max) == (-16.0, -12.0)
        assert s.runs.main.sim.world.movers[0].z_min == -16.0  # the run is on the edit
        # at the bottom / the surface: no bound (seabed to surface), as a file without them
        s.world.edit(edit3d.set_height, 0, -20.0, 0.0)
        o = s.frame().scenario.obstacles[0]
        assert o.z_min is None and o.z_max is None
        with pytest.raises(ScenarioError, match=r"obstacles\[0\].z_min: -5 m is not below"):
            s.world.edit(edit3d.set_height, 0, -5.0, -15.0)
        s.world.edit(edit3d.set_depths, -8.0, -12.0)
        sc = s.frame().scenario
        assert (sc.start.z, sc.goal.z) == (-8.0, -12.0)
        assert s.runs.main.sim.depth_state.z == -8.0
        s.world.edit(we.set_start, 10.0, 12.0, 0.5)  # moved in the plane: its depth kept
        assert s.frame().scenario.start.z == -8.0
        with pytest.raises(ScenarioError, match=r"start.z: -30.0 lies outside the depth"):
            s.world.edit(edit3d.set_depths, -30.0, -12.0)  # below the bottom
        assert s.frame().scenario.start.z == -8.0  # the world kept
    finally:
        s.close()


def test_heights_need_a_3d_world():
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]: a height needs a 3D world"):
        edit3d.set_height(load_scenario("convergence"), 0, -5.0, -1.0)
