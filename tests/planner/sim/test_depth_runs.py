"""3D runs (issue 22): every bundled 3D world reached without collision by MPC-FMCBF,
its trajectory in the water between seabed and surface, its row with the depth
clearance; planners that plan in 2D only refused by name."""

import math

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, bundled_names, load_scenario
from planner.planners.base import ParamError
from planner.sim.run import RunTask, run_to_end
from planner.sim.simulation3d import Simulation3D, make_simulation

WORLDS = bundled_names(depth=True)


def test_the_three_3d_worlds_are_bundled():
    assert set(WORLDS) == {"seamount", "canyon", "coastal-shelf"}


@pytest.mark.parametrize("name", WORLDS)
def test_mpc_fmcbf_reaches_every_3d_world_without_collision(name):
    sc = load_scenario(name)
    sim = make_simulation(sc)
    assert isinstance(sim, Simulation3D)
    res = sim.run()
    m = res.metrics
    assert m.status == "reached" and m.reached and not m.collided, m
    assert m.min_clearance > 0.2 and m.min_depth_clearance >= m.min_clearance
    tr = res.trajectory.to_dict()
    assert len(tr["z"]) == len(tr["w"]) == len(tr["x"]) == len(tr["t"])
    x, y, z = (np.asarray(tr[k]) for k in ("x", "y", "z"))
    # every sampled state in the water: below the surface, above the seabed
    assert (z < sc.map.depth.top).all()
    assert (z > sim.world.seabed.height(x, y)).all()
    g = sc.goal
    assert math.dist((x[-1], y[-1], z[-1]), (g.x, g.y, g.z)) <= g.tolerance
    assert max(abs(w) for w in tr["w"]) <= (sc.vehicle.w_max or 0.5) + 1e-9


def test_a_2d_only_planner_is_refused_in_a_3d_world_naming_the_field():
    data = load_scenario("seamount").model_dump(mode="json")
    data["planner"] = {"name": "astar"}
    from planner.contract.scenario import parse_scenario

    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert exc.value.errors[0].startswith("planner.name: 'astar' plans in 2D only")
    with pytest.raises(ParamError, match="planner.name: 'mpc-apfcbf' plans in 2D only"):
        run_to_end(RunTask(load_scenario("seamount").model_dump_json(), "mpc-apfcbf", {}))


def test_a_vertical_current_drifts_the_vehicle_and_the_plan_predicts_it():
    """A uniform current with a vertical part: the plant drifts with it (the heave's
    z' = w + cz), the planner predicts it, and the run still reaches without collision."""
    from planner.contract.scenario import parse_scenario

    data = load_scenario("seamount").model_dump(mode="json")
    data["environment"] = {"current": {"kind": "uniform", "velocity": [0.1, 0.0, -0.05]}}
    sim = make_simulation(parse_scenario(data))
    assert sim.current_z == -0.05 and sim.observation().current_z == -0.05
    rec = sim.step()
    assert rec.decision.predicted.shape[1] == 4  # [x, y, psi, z]
    # the plan's heights: the commanded w plus the current's -0.05 m/s, step by step
    dz = np.diff(rec.decision.predicted[:, 3])
    np.testing.assert_allclose(dz, (rec.decision.w - 0.05) * 0.1, atol=1e-12)
    m = sim.run().metrics
    assert m.reached and not m.collided
