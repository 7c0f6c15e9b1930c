"""GET /api/scenarios, GET /api/scenarios/{name}, POST /api/scenarios/validate."""

from __future__ import annotations

from planner.contract.scenario import bundled_names, parse_scenario
from tests.helpers.rest import tiny


def test_lists_every_bundled_scenario(client):
    r = client.get("/api/scenarios")
    assert r.status_code == 200
    names = [s["name"] for s in r.json()["items"]]
    assert names == bundled_names()
    first = r.json()["items"][0]
    assert first["href"] == f"/api/scenarios/{first['name']}"


def test_get_one_is_a_valid_scenario_file(client):
    r = client.get("/api/scenarios/narrow-waterway")
    assert r.status_code == 200
    sc = parse_scenario(r.json())
    assert sc.name == "narrow-waterway" and len(sc.obstacles) > 0


def test_unknown_scenario_is_404_naming_it(client):
    r = client.get("/api/scenarios/no-such-world")
    assert r.status_code == 404
    assert r.json()["errors"][0]["field"] == "name"


def test_paths_are_not_scenario_names(client):
    assert client.get("/api/scenarios/..%2Fpyproject").status_code == 404


def test_validate_valid(client):
    r = client.post("/api/scenarios/validate", json=tiny())
    assert r.status_code == 200
    body = r.json()
    assert body["valid"] is True and body["errors"] == [] and body["sync_ok"] is True
    assert body["grid_cells"] == 21 * 21


def test_validate_reports_field_errors(client):
    bad = tiny(map={"width": -1, "height": 20}, obstacles=[{"kind": "hexagon"}])
    body = client.post("/api/scenarios/validate", json=bad).json()
    assert body["valid"] is False
    fields = {e["field"] for e in body["errors"]}
    assert "map.width" in fields and any(f.startswith("obstacles[0]") for f in fields)


def test_validate_non_object(client):
    body = client.post("/api/scenarios/validate", json=[1, 2]).json()
    assert body["valid"] is False and body["errors"][0]["field"] == "(root)"


def test_validate_notes_a_scenario_too_big_for_plan(client):
    body = client.post("/api/scenarios/validate",
                       json=tiny(simulation={"max_time": 100})).json()
    assert body["valid"] is True and body["sync_ok"] is False
    assert "POST /api/jobs" in body["notes"][0]


def test_validate_reports_limit_and_param_errors(client):
    body = client.post("/api/scenarios/validate", json=tiny(
        simulation={"max_time": 1000})).json()
    assert body["valid"] is False
    assert body["errors"][0]["field"] == "simulation.max_time"
    assert "AUV_MAX_SIM_TIME" in body["errors"][0]["message"]
    body = client.post("/api/scenarios/validate", json=tiny(
        planner={"params": {"gamma": -5}})).json()
    assert body["valid"] is False
    assert body["errors"][0]["field"] == "planner.params.gamma"
