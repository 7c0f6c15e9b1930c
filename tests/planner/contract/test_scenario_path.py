"""apply_scenario_path: the sweep syntax's dotted scenario paths."""

import pytest

from planner.contract.path import apply_scenario_path, is_scenario_path
from planner.contract.scenario import parse_scenario
from tests.helpers.worlds import open_map


def test_sets_a_nested_field_creating_missing_objects_and_leaves_the_input():
    base = open_map()
    out = apply_scenario_path(base, "environment.current.velocity", [0.2, 0.0])
    assert out["environment"] == {"current": {"velocity": [0.2, 0.0]}}
    assert "environment" not in base
    out = apply_scenario_path(out, "environment.current.kind", "uniform")
    assert parse_scenario(out).environment.current.velocity == (0.2, 0.0)


def test_indexes_lists_both_ways():
    base = open_map(obstacles=[{"kind": "circle", "center": [20, 20], "radius": 2.0},
                               {"kind": "circle", "center": [10, 30], "radius": 1.0}])
    a = apply_scenario_path(base, "obstacles[1].radius", 3.0)
    b = apply_scenario_path(base, "obstacles.1.radius", 3.0)
    assert a == b and a["obstacles"][1]["radius"] == 3.0 and a["obstacles"][0]["radius"] == 2.0


def test_noise_and_hull_paths_validate_through_the_contract():
    out = apply_scenario_path(open_map(), "sensing.noise.miss_rate", 0.05)
    out = apply_scenario_path(out, "vehicle.radius", 0.5)
    sc = parse_scenario(out)
    assert sc.sensing.noise.miss_rate == 0.05 and sc.vehicle.radius == 0.5


@pytest.mark.parametrize(("path", "why"), [
    ("obstacles[5].radius", "no element 5"),
    ("map.width.x", "width is not an object"),
    ("map[0]", "map is not a list"),
    ("obstacles[x].radius", "malformed index"),
    ("", "dotted field path"),
])
def test_a_path_that_cannot_be_set_is_refused_naming_it(path, why):
    with pytest.raises(ValueError) as exc:
        apply_scenario_path(open_map(), path, 1.0)
    assert why in str(exc.value) and str(exc.value).startswith(f"{path}:")


def test_planner_parameters_are_not_scenario_paths():
    assert not is_scenario_path("gamma") and not is_scenario_path("k_sigma")
    assert is_scenario_path("environment.current.velocity")
    assert is_scenario_path("obstacles[0].radius")
