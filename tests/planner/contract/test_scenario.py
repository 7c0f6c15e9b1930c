"""The scenario file contract: accepted as written, refused with the field named."""

import json

import pytest

from planner.contract.scenario import (
    ScenarioError,
    bundled_names,
    dumps_scenario,
    json_schema,
    load_scenario,
    loads_scenario,
    parse_scenario,
    save_scenario,
)
from tests.helpers.worlds import open_map

CONTRACT_EXAMPLE = {
    "format": 1,
    "name": "narrow-waterway",
    "description": "3 m gaps between walls; the sonar discovers them.",
    "map": {"width": 100.0, "height": 100.0, "resolution": 0.5},
    "start": {"x": 3.0, "y": 2.0, "heading": 0.785},
    "goal": {"x": 85.0, "y": 92.0, "tolerance": 1.0},
    "obstacles": [
        {"kind": "polygon", "points": [[10, 10], [40, 10], [40, 12], [10, 12]]},
        {"kind": "circle", "center": [60, 40], "radius": 4.0},
        {"kind": "circle", "center": [50, 70], "radius": 3.0, "velocity": [0.5, -0.525]},
        {"kind": "raster", "origin": [0, 0], "cell": 1.0,
         "rows": ["....##", "...###", "......"]},
    ],
    "sensing": {"mode": "local", "sonar_range": 30.0},
    "planner": {"name": "mpc-fmcbf", "params": {"gamma": 0.035}},
    "simulation": {"dt": 0.01, "max_time": 400.0, "seed": 0},
}


def test_contract_example_is_accepted_as_written():
    sc = parse_scenario(CONTRACT_EXAMPLE)
    assert sc.obstacles[2].velocity == (0.5, -0.525)
    assert sc.obstacles[3].rows[0] == "....##"
    assert sc.planner.params == {"gamma": 0.035}


def test_only_required_fields_get_defaults():
    sc = parse_scenario({k: CONTRACT_EXAMPLE[k] for k in
                         ("format", "map", "start", "goal", "obstacles")})
    assert sc.sensing.mode == "global" and sc.sensing.sonar_range == 30.0
    assert sc.planner.name == "mpc-fmcbf"
    assert sc.simulation.dt == 0.01


def test_save_and_load_round_trip(tmp_path):
    sc = parse_scenario(CONTRACT_EXAMPLE)
    path = tmp_path / "w.json"
    save_scenario(sc, path)
    again = load_scenario(path)
    assert again == sc
    assert json.loads(dumps_scenario(again))["obstacles"][3]["kind"] == "raster"


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["obstacles"][1].update(radius=0), "obstacles[1].radius"),
        (lambda d: d["obstacles"][1].update(radius=-2), "obstacles[1].radius"),
        (lambda d: d.update(format=2), "format"),
        (lambda d: d["map"].update(width=0), "map.width"),
        (lambda d: d["goal"].update(tolerance=0), "goal.tolerance"),
        (lambda d: d["start"].update(x=60, y=40), "start"),
        (lambda d: d["goal"].update(x=500), "goal"),
        (lambda d: d["obstacles"][0].update(points=[[0, 0], [10, 10], [10, 0], [0, 10]]),
         "obstacles[0].points"),
        (lambda d: d["obstacles"][3].update(rows=["..#", ".x."]), "obstacles[3].rows"),
        (lambda d: d["obstacles"][3].update(rows=["..#", "."]), "obstacles[3].rows"),
        (lambda d: d["obstacles"].append({"kind": "blob"}), "obstacles[4]"),
        (lambda d: d["sensing"].update(mode="psychic"), "sensing.mode"),
        (lambda d: d["planner"].update(name="dijkstra"), "planner.name"),
        (lambda d: d["planner"]["params"].update(gamma="abc"), "planner.params.gamma"),
        (lambda d: d["planner"]["params"].update(gamma=2.0), "planner.params.gamma"),
        (lambda d: d["planner"]["params"].update(wobble=1), "planner.params.wobble"),
        (lambda d: d["simulation"].update(max_time=-1), "simulation.max_time"),
        (lambda d: d.update(obstacel=[]), "obstacel"),
        (lambda d: d.pop("goal"), "goal"),
    ],
)
def test_bad_files_are_refused_with_the_field_named(mutate, field):
    data = json.loads(json.dumps(CONTRACT_EXAMPLE))
    mutate(data)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert any(e.startswith(field) for e in exc.value.errors), exc.value.errors


def test_not_json_is_refused():
    with pytest.raises(ScenarioError) as exc:
        loads_scenario("{not json")
    assert exc.value.errors[0].startswith("(file)")


def test_json_schema_names_every_top_level_field():
    props = json_schema()["properties"]
    for key in ("format", "map", "start", "goal", "obstacles", "sensing", "planner",
                "simulation"):
        assert key in props


def test_bundled_scenarios_load_by_name():
    assert {"convergence", "narrow-waterway", "moving-obstacles", "coastal"} <= set(
        bundled_names())
    moving = load_scenario("moving-obstacles")
    vels = sorted(tuple(o.velocity) for o in moving.obstacles
                  if getattr(o, "velocity", None))
    assert vels == [(-0.2, 0.2), (0.5, -0.525)]
    assert load_scenario("narrow-waterway").sensing.mode == "local"
    assert load_scenario("coastal").sensing.mode == "global"


def test_coastal_raster_is_the_real_land_mask():
    pytest.importorskip("roaring_landmask")
    import numpy as np

    from planner.worlds.coast import BBox, land_cells, landmask

    sc = load_scenario("coastal")
    rows = sc.obstacles[0].rows
    assert len(rows) == 100 and all(len(r) == 100 for r in rows)
    land = land_cells(landmask(), BBox(*sc.metadata["bbox"]), 100)
    ours = np.array([[c == "#" for c in r] for r in rows])
    assert (ours == land).all()


def test_open_map_helper_is_valid():
    assert parse_scenario(open_map()).map.width == 40.0


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["obstacles"][1].update(center=[float("inf"), 0]), "obstacles[1].center[0]"),
        (lambda d: d["obstacles"][1].update(center=[1e308, 1e308], radius=1e308),
         "obstacles[1].radius"),
        (lambda d: d["simulation"].update(dt=5e-324), "simulation"),
        (lambda d: d["map"].update(width=1e-9), "map"),
        (lambda d: d["start"].update(heading=float("nan")), "start.heading"),
    ],
)
def test_extreme_numbers_are_refused_not_crashed_on(mutate, field):
    data = json.loads(json.dumps(CONTRACT_EXAMPLE))
    mutate(data)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data)
    assert any(e.startswith(field) for e in exc.value.errors), exc.value.errors


def test_a_folder_named_like_a_bundled_scenario_does_not_hide_it(tmp_path, monkeypatch):
    (tmp_path / "coastal").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_scenario("coastal").name == "coastal"
    with pytest.raises(ScenarioError) as exc:
        load_scenario(tmp_path)
    assert "neither a file nor a bundled scenario" in exc.value.errors[0]


# -- strict numbers, plain JSON values, full error paths (issue 10) ----------------------


def _tiny(**changes):
    sc = {"format": 1, "name": "tiny", "map": {"width": 20.0, "height": 20.0, "resolution": 1.0},
          "start": {"x": 2.0, "y": 2.0}, "goal": {"x": 17.0, "y": 17.0},
          "obstacles": [{"kind": "circle", "center": [10.0, 10.0], "radius": 2.0}]}
    return {**sc, **changes}


@pytest.mark.parametrize("width", ["20", True])
def test_a_number_given_as_text_or_boolean_is_refused_not_coerced(width):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_tiny(map={"width": width, "height": 20.0}))
    assert exc.value.errors[0].startswith("map.width: ")


def test_integers_still_count_as_numbers_and_arrays_as_points():
    sc = parse_scenario(_tiny(map={"width": 20, "height": 20, "resolution": 1},
                              obstacles=[{"kind": "circle", "center": [10, 10], "radius": 2}]))
    assert sc.map.width == 20.0 and sc.obstacles[0].center == (10.0, 10.0)


@pytest.mark.parametrize("metadata, field", [
    ({"x": float("nan")}, "metadata.x"),
    ({"x": [1.0, float("inf")]}, "metadata.x[1]"),
])
def test_non_finite_values_are_refused_anywhere(metadata, field):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_tiny(metadata=metadata))
    assert exc.value.errors[0].startswith(f"{field}: ")
    assert "finite" in exc.value.errors[0]


def test_deep_nesting_and_lone_surrogates_name_their_field():
    deep: list = []
    for _ in range(900):
        deep = [deep]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_tiny(metadata={"x": deep}))
    assert exc.value.errors[0].startswith("metadata.x[0][0]")
    assert "nested more than 64 levels" in exc.value.errors[0]
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_tiny(name="\ud800"))
    assert exc.value.errors[0].startswith("name: ") and "surrogate" in exc.value.errors[0]
    exc.value.errors[0].encode("utf-8")  # the message itself is valid text
