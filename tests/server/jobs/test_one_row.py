"""One row shape everywhere: a CLI run and a REST job run of the same world and planner
give the same row (docs/scenario-format.md, "Results"), wall-clock keys aside."""

from __future__ import annotations

import json

from planner.cli import main
from planner.sim.run import deterministic
from tests.helpers.rest import tiny, wait_job


def _cli_rows(argv: list[str], capsys) -> list[dict]:
    capsys.readouterr()
    assert main(argv + ["--json", "--no-progress", "--workers", "1"]) == 0
    return json.loads(capsys.readouterr().out)


def _job_rows(client, body: dict) -> list[dict]:
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 202, r.text
    job = wait_job(client, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded", job
    return [run["metrics"] for run in job["results"]]


def test_a_cli_sweep_row_equals_the_rest_job_row(client, tmp_path, capsys):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(tiny()))
    cli = _cli_rows(["sweep", str(path), "--planner", "mpc-fmcbf",
                     "--param", "gamma=0.035,0.35"], capsys)
    rest = _job_rows(client, {"scenario": tiny(), "planners": ["mpc-fmcbf"],
                              "sweep": {"gamma": [0.035, 0.35]}})
    assert [r["gamma"] for r in cli] == [0.035, 0.35]
    assert cli[0]["min_clearance"] != cli[1]["min_clearance"]  # two different runs
    assert [deterministic(r) for r in rest] == [deterministic(r) for r in cli]
    for key in ("scenario", "seed", "planner", "params", "status", "reached",
                "min_clearance", "step_time_ms", "field_updates"):
        assert key in rest[0]


def test_a_cli_compare_row_equals_the_rest_run_row(client, tmp_path, capsys):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(tiny()))
    cli = _cli_rows(["compare", str(path), "--planners", "astar,mpc-dc"], capsys)
    rest = _job_rows(client, {"runs": [tiny(planner={"name": "astar"}),
                                       tiny(planner={"name": "mpc-dc"})]})
    assert [r["planner"] for r in rest] == ["astar", "mpc-dc"]
    assert "planner_stats" in rest[0]  # A* reports its planning, through the same row
    assert [deterministic(r) for r in rest] == [deterministic(r) for r in cli]



def test_a_cli_run_of_a_3d_world_equals_its_rest_job_row(tmp_path, capsys):
    """`auv-sandbox run seamount --json` and the REST job of the same world (issue 22),
    on a server whose limits admit the 101 x 101 x 21 grid and its 300 s."""
    from fastapi.testclient import TestClient

    from planner.contract.scenario import load_scenario
    from server.app import create_app
    from tests.helpers.rest import test_settings

    capsys.readouterr()
    assert main(["run", "seamount", "--json", "--no-progress"]) == 0
    cli = json.loads(capsys.readouterr().out)
    settings = test_settings(tmp_path, max_grid_cells=300_000, max_sim_time=400.0)
    with TestClient(create_app(settings)) as client:
        rest = _job_rows(client, {"scenario": load_scenario("seamount").model_dump(mode="json")})
    assert cli["reached"] and not cli["collided"] and cli["min_depth_clearance"] > 0
    assert [deterministic(r) for r in rest] == [deterministic(cli)]
