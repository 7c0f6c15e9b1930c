"""POST /api/plan: a bounded run answered synchronously, or a problem naming the field."""

from __future__ import annotations

from tests.helpers.rest import tiny

CONTRACT_METRICS = {"reached", "collided", "min_clearance", "path_length", "travel_time",
                    "steps", "step_time_ms", "infeasible_steps", "planner"}


def test_plan_returns_contract_metrics_and_trajectory(client):
    r = client.post("/api/plan", json=tiny())
    assert r.status_code == 200, r.text
    body = r.json()
    assert CONTRACT_METRICS <= set(body["metrics"])
    assert set(body["metrics"]["step_time_ms"]) == {"median", "p95", "max"}
    assert body["metrics"]["reached"] is True and body["metrics"]["collided"] is False
    traj = body["trajectory"]
    assert set(traj) == {"t", "x", "y", "heading", "u", "r"}
    n = len(traj["t"])
    assert n > 10 and all(len(v) == n for v in traj.values())
    assert (traj["x"][0], traj["y"][0]) == (2.0, 2.0)
    assert body["planner"] == "mpc-fmcbf" and body["scenario"] == "tiny"


def test_plan_invalid_scenario_is_422_problem_naming_the_field(client):
    bad = tiny(obstacles=[{"kind": "circle", "center": [10, 10], "radius": -1}])
    r = client.post("/api/plan", json=bad)
    assert r.status_code == 422
    assert r.headers["content-type"].startswith("application/problem+json")
    p = r.json()
    assert p["status"] == 422 and p["type"].endswith("invalid-input")
    assert p["errors"][0]["field"] == "obstacles[0].radius"
    assert "obstacles[0].radius" in p["detail"]


def test_plan_start_inside_obstacle_names_start(client):
    r = client.post("/api/plan", json=tiny(start={"x": 10, "y": 10}))
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "start"


def test_plan_format_2_is_refused(client):
    r = client.post("/api/plan", json=tiny(format=2))
    assert r.status_code == 422
    assert r.json()["errors"][0] == {"field": "format",
                                     "message": "only format 1 is supported by this version"}


def test_plan_bad_planner_param_names_it(client):
    r = client.post("/api/plan", json=tiny(planner={"name": "mpc-fmcbf",
                                                    "params": {"gamma": "abc"}}))
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "planner.params.gamma"
    r = client.post("/api/plan", json=tiny(planner={"name": "mpc-fmcbf",
                                                    "params": {"nonsense": 1}}))
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "planner.params.nonsense"


def test_plan_too_long_for_sync_is_413_pointing_to_jobs(client, settings):
    r = client.post("/api/plan", json=tiny(simulation={"max_time": 100.0}))
    assert r.status_code == 413
    p = r.json()
    assert p["errors"][0]["field"] == "simulation.max_time"
    assert "POST /api/jobs" in p["detail"] and p["type"].endswith("use-a-job")


def test_plan_too_many_cells_for_sync_is_413(client):
    r = client.post("/api/plan", json=tiny(map={"width": 60, "height": 60, "resolution": 1.0}))
    assert r.status_code == 413
    assert r.json()["errors"][0]["field"] == "map.resolution"


def test_over_the_server_limit_is_422_naming_the_setting(client):
    r = client.post("/api/plan", json=tiny(simulation={"max_time": 500.0}))
    assert r.status_code == 422
    assert "AUV_MAX_SIM_TIME" in r.json()["errors"][0]["message"]


def test_body_over_the_size_limit_is_413(client, settings):
    big = tiny(description="x" * (settings.max_request_bytes + 10))
    r = client.post("/api/plan", json=big)
    assert r.status_code == 413
    assert r.headers["content-type"].startswith("application/problem+json")
    assert "AUV_MAX_REQUEST_BYTES" in r.json()["detail"]


def test_not_json_is_422(client):
    r = client.post("/api/plan", content=b"{not json", headers={"content-type":
                                                                 "application/json"})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "(body)"


def test_unknown_route_is_a_problem(client):
    r = client.get("/api/nothing-here")
    assert r.status_code == 404
    assert r.json()["errors"][0]["field"] == "path"
