"""Jobs: both body forms, idempotent resubmission, status and progress, results as JSON
and CSV, cancel, paging, and the 404/409/413/422 answers."""

from __future__ import annotations

import csv
import io

import pytest

from tests.helpers.rest import tiny, wait_job


@pytest.fixture(scope="module")
def sweep_job(client):
    body = {"scenario": tiny(), "planners": ["mpc-fmcbf"],
            "sweep": {"gamma": [0.035, 0.15]}, "seeds": [0, 1], "label": "sweep"}
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 202, r.text
    return wait_job(client, r.json()["id"])


def test_submit_answers_202_with_an_id_at_once(client):
    r = client.post("/api/jobs", json={"runs": [tiny()]})
    assert r.status_code == 202
    job = r.json()
    assert job["status"] in ("queued", "running") and len(job["id"]) == 32
    assert r.headers["location"] == f"/api/jobs/{job['id']}"
    assert job["progress"]["total"] == 1
    wait_job(client, job["id"])


def test_sweep_runs_the_cartesian_product(client, sweep_job):
    assert sweep_job["status"] == "succeeded"
    assert sweep_job["progress"] == {"done": 4, "total": 4, "queued": 0, "running": 0,
                                     "succeeded": 4, "failed": 0, "cancelled": 0}
    combos = {(r["params"]["gamma"], r["seed"]) for r in sweep_job["results"]}
    assert combos == {(0.035, 0), (0.035, 1), (0.15, 0), (0.15, 1)}
    for run in sweep_job["results"]:
        assert run["metrics"]["reached"] is True and run["attempts"] == 1


def test_gamma_changes_the_run(sweep_job):
    by_gamma = {r["params"]["gamma"]: r["metrics"]["path_length"]
                for r in sweep_job["results"]}
    assert by_gamma[0.035] != by_gamma[0.15]


def test_a_bundled_scenario_by_name_is_resolved_and_held_to_the_limits(client):
    # the test server's grid limit (20 000 nodes) is below convergence's 201 x 201
    r = client.post("/api/jobs", json={"scenario": "convergence", "seeds": [3]})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "scenario.map.resolution"
    assert "AUV_MAX_GRID_CELLS" in r.json()["errors"][0]["message"]


def test_runs_form(client):
    r = client.post("/api/jobs", json={"runs": [tiny(), tiny(goal={"x": 17, "y": 3})]})
    job = wait_job(client, r.json()["id"])
    assert job["status"] == "succeeded" and len(job["results"]) == 2


def test_run_detail_has_scenario_and_trajectory(client, sweep_job):
    r = client.get(f"/api/jobs/{sweep_job['id']}/runs/1")
    assert r.status_code == 200
    run = r.json()
    assert run["scenario"]["simulation"]["seed"] == 1
    assert len(run["trajectory"]["t"]) == len(run["trajectory"]["x"]) > 10
    assert client.get(f"/api/jobs/{sweep_job['id']}/runs/99").status_code == 404


def test_results_json_and_csv(client, sweep_job):
    r = client.get(f"/api/jobs/{sweep_job['id']}/results")
    assert r.status_code == 200
    body = r.json()
    assert body["complete"] is True and len(body["runs"]) == 4
    r = client.get(f"/api/jobs/{sweep_job['id']}/results", params={"format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == 4
    assert {"index", "planner", "seed", "param.gamma", "reached", "min_clearance",
            "path_length", "step_time_ms.median"} <= set(rows[0])
    assert float(rows[0]["path_length"]) == body["runs"][0]["metrics"]["path_length"]
    r = client.get(f"/api/jobs/{sweep_job['id']}/results", headers={"accept": "text/csv"})
    assert r.text.splitlines()[0].startswith("job_id,index")


def test_idempotent_resubmission_returns_the_same_job(client):
    body = {"runs": [tiny()]}
    a = client.post("/api/jobs", json=body, headers={"Idempotency-Key": "retry-1"})
    b = client.post("/api/jobs", json=body, headers={"Idempotency-Key": "retry-1"})
    assert a.status_code == b.status_code == 202
    assert a.json()["id"] == b.json()["id"]
    assert b.headers["idempotent-replayed"] == "true"
    c = client.post("/api/jobs", json={"runs": [tiny(), tiny()]},
                    headers={"Idempotency-Key": "retry-1"})
    assert c.status_code == 409
    assert c.json()["errors"][0]["field"] == "header.idempotency-key"
    wait_job(client, a.json()["id"])


def test_cancel(client):
    r = client.post("/api/jobs", json={"scenario": tiny(), "seeds": list(range(30))})
    job_id = r.json()["id"]
    r = client.delete(f"/api/jobs/{job_id}")
    assert r.status_code == 200
    job = r.json()
    assert job["status"] == "cancelled" and job["error"] == "cancelled by request"
    assert job["progress"]["cancelled"] >= 25
    again = client.get(f"/api/jobs/{job_id}").json()
    assert again["status"] == "cancelled"
    assert client.delete(f"/api/jobs/{job_id}").status_code == 409


def test_cancel_finished_job_is_409(client, sweep_job):
    r = client.delete(f"/api/jobs/{sweep_job['id']}")
    assert r.status_code == 409
    assert r.json()["errors"][0]["field"] == "job_id"


def test_unknown_job_is_404(client):
    for method, path in (("get", "/api/jobs/nope"), ("delete", "/api/jobs/nope"),
                         ("get", "/api/jobs/nope/results"), ("get", "/api/jobs/nope/runs/0")):
        r = getattr(client, method)(path)
        assert r.status_code == 404, path
        assert r.json()["errors"][0]["field"] == "job_id"


def test_paging(client, sweep_job):
    total = client.get("/api/jobs").json()["total"]
    assert total >= 3
    seen = []
    url = "/api/jobs?limit=2"
    while url:
        page = client.get(url).json()
        assert page["total"] == total and len(page["items"]) <= 2
        seen += [j["id"] for j in page["items"]]
        url = page["next"]
    assert len(seen) == total == len(set(seen))
    created = [j["created_at"] for j in client.get(f"/api/jobs?limit={total}").json()["items"]]
    assert created == sorted(created, reverse=True)
    ok = client.get("/api/jobs", params={"status": "succeeded"}).json()
    assert all(j["status"] == "succeeded" for j in ok["items"])
    assert client.get("/api/jobs", params={"limit": 0}).status_code == 422
    r = client.get("/api/jobs", params={"limit": 500})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "limit"


@pytest.mark.parametrize(("body", "field"), [
    ({}, "scenario"),
    ({"scenario": tiny(), "runs": [tiny()]}, "scenario"),
    ({"runs": [tiny()], "seeds": [1]}, "seeds"),
    ({"runs": []}, "runs"),
    ({"runs": [tiny(), tiny(map={"width": 0, "height": 5})]}, "runs[1].map.width"),
    ({"scenario": "atlantis"}, "scenario"),
    ({"scenario": tiny(), "planners": ["warp-drive"]}, "planners[0]"),
    ({"scenario": tiny(), "sweep": {"gamma": ["abc"]}}, "sweep.gamma"),
    ({"scenario": tiny(), "sweep": {"flux": [1]}}, "sweep.flux"),
    ({"scenario": tiny(), "sweep": {"gamma": []}}, "sweep.gamma"),
    ({"scenario": tiny(simulation={"max_time": 1000})}, "scenario.simulation.max_time"),
    ({"scenario": tiny(), "seeds": list(range(51))}, "sweep"),
    ({"runs": [tiny()] * 51}, "runs"),
    ({"scenario": tiny(), "bogus": 1}, "bogus"),
])
def test_bad_jobs_are_422_naming_the_field(client, body, field):
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["field"] == field, r.json()


def test_job_body_over_the_size_limit_is_413(client, settings):
    n = settings.max_request_bytes // 200
    r = client.post("/api/jobs", json={"runs": [tiny()] * n})
    assert r.status_code == 413


@pytest.mark.parametrize("seeds", [[-1], [2**40], [2**64]])
def test_out_of_range_seeds_are_refused_with_the_seed_named(client, seeds):
    resp = client.post("/api/jobs", json={"scenario": tiny(), "seeds": seeds})
    assert resp.status_code == 422
    assert resp.json()["errors"][0]["field"] == "seeds[0]"
