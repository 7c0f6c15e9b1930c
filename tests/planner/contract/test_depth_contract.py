"""The contract's depth section (docs/scenario-format.md, "Depth"): a 3D file loads, a
2D file saves as before, every bad value is refused naming its field."""

import copy
import json

import pytest

from planner.cli import main
from planner.contract.scenario import (
    ScenarioError,
    dumps_scenario,
    load_scenario,
    parse_scenario,
)

SEAMOUNT = load_scenario("seamount").model_dump(mode="json")


def _with(**paths):
    d = copy.deepcopy(SEAMOUNT)
    for path, value in paths.items():
        *head, last = path.split("__")
        node = d
        for k in head:
            node = node[int(k)] if k.isdigit() else node[k]
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return d


def _error(data) -> str:
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    return exc.value.errors[0]


def test_the_contracts_example_loads_as_written():
    sc = load_scenario("seamount")
    assert sc.is_3d and sc.map.depth.layers == 21 and sc.seabed.kind == "seamount"
    assert sc.obstacles[1].velocity == (0.3, 0.0, 0.05) and sc.obstacles[0].z_max == -8.0
    assert sc.sensing.vertical_aperture == 0.6 and sc.vehicle.w_max == 0.5
    again = parse_scenario(json.loads(dumps_scenario(sc)))
    assert again == sc


def test_a_2d_file_dumps_without_any_depth_field():
    d = json.loads(dumps_scenario(load_scenario("moving-obstacles")))
    text = json.dumps(d)
    for key in ("depth", "seabed", '"z"', "z_min", "z_max", "vertical_aperture", "w_max",
                "w_rate"):
        assert key not in text


@pytest.mark.parametrize("data, field", [
    (_with(start__z=None), "start.z: required in a 3D world"),
    (_with(goal__z=-25.0), "goal.z: -25.0 lies outside the depth"),
    (_with(start__x=50.0, start__y=50.0, start__z=-8.0), "start.z: lies inside seabed"),
    (_with(start__z=0.0), "start.z: lies inside surface"),
    (_with(goal__x=30.0, goal__y=70.0, goal__z=-12.0), "goal.z: lies inside obstacles[0]"),
    (_with(obstacles__0__z_min=-5.0), "obstacles[0].z_min: must lie below z_max"),
    (_with(obstacles__1__z_min=None), "obstacles[1].velocity: a vertical component needs"),
    (_with(map__depth__bottom=1.0), "map.depth.bottom: must lie below top"),
    (_with(seabed__radius=-1.0), "seabed.radius"),
    (_with(seabed__kind="volcano"), "seabed"),
    (_with(sensing__vertical_aperture=2.0), "sensing.vertical_aperture"),
    (_with(sensing__noise={"range_sigma": 0.1}), "sensing.noise: not in a 3D world"),
    (_with(planner={"name": "mpc-fmcbf", "params": {"solver": "casadi"}}),
     "planner.params.solver: a 3D world (map.depth) plans with the sampled search"),
    (_with(planner={"name": "fmm"}), "planner.name: 'fmm' plans in 2D only"),
    (_with(map__depth=None), "seabed: only a 3D world has it"),
])
def test_a_bad_3d_value_is_refused_naming_its_field(data, field):
    assert _error(data).startswith(field)


def test_a_2d_world_refuses_a_depth_field():
    d = load_scenario("convergence").model_dump(mode="json")
    d["start"]["z"] = -3.0
    assert _error(d).startswith("start.z: only a 3D world has it (set map.depth)")
    d = load_scenario("moving-obstacles").model_dump(mode="json")
    d["obstacles"][-1]["velocity"] = [0.5, -0.5, 0.1]
    assert _error(d).startswith(f"obstacles[{len(d['obstacles']) - 1}].velocity: only a 3D")


def test_the_cli_refuses_a_bad_3d_file_with_exit_code_2(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_with(start__z=None)))
    assert main(["run", str(path), "--json", "--no-progress"]) == 2
    assert "start.z: required in a 3D world" in capsys.readouterr().err
