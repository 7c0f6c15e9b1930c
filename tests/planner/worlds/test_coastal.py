"""The bundled coastal scenario at the paper's scale (scenarios/generators/coastal.py):
`auv-sandbox compare coastal --planners mpc-fmcbf,astar` on the committed file."""

from __future__ import annotations

import json

from planner.cli import main


def test_coastal_compare_matches_the_papers_scale(capsys):
    assert main(["compare", "coastal", "--planners", "mpc-fmcbf,astar", "--json",
                 "--workers", "1", "--no-progress"]) == 0
    rows = {r["planner"]: r for r in json.loads(capsys.readouterr().out)}
    astar, fmcbf = rows["astar"], rows["mpc-fmcbf"]
    assert astar["reached"] and 150.0 <= astar["path_length"] <= 230.0  # the paper's 191 m
    assert fmcbf["reached"] and not fmcbf["collided"], fmcbf
    assert fmcbf["min_clearance"] >= 1.0
    assert fmcbf["path_length"] <= 1.1 * astar["path_length"]


def test_the_large_world_is_a_1001_node_real_coast_with_local_sonar():
    from planner.contract.scenario import load_scenario, scenario_dir

    path = scenario_dir() / "archipelago-500m.json"
    assert path.stat().st_size < 2_000_000
    sc = load_scenario("archipelago-500m")
    assert sc.map.shape == (1001, 1001)
    assert sc.sensing.mode == "local" and sc.sensing.sonar_range == 30.0
    assert "GSHHG" in sc.description and sc.metadata["bbox"] == [15.1, 43.7, 15.5, 44.0]
