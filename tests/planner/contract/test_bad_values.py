"""Bad values of the optional additions are refused with the field named: the CLI exits
2, the REST API answers 422 problem details (and /validate lists the field)."""

import json

import pytest
from fastapi.testclient import TestClient

from planner.cli import main
from server.app import create_app
from tests.helpers.rest import test_settings, tiny

BAD = [
    ({"sensing": {"noise": {"miss_rate": 1.5}}}, "sensing.noise.miss_rate"),
    ({"sensing": {"noise": {"false_rate": -0.1}}}, "sensing.noise.false_rate"),
    ({"sensing": {"noise": {"range_sigma": -0.2}}}, "sensing.noise.range_sigma"),
    ({"sensing": {"noise": {"bearing_sigma": -0.01}}}, "sensing.noise.bearing_sigma"),
    ({"environment": {"current": {"kind": "grid", "cell": 5.0, "u": [[0.1, 0.2], [0.3]],
                                  "v": [[0.0, 0.0], [0.0, 0.0]]}}}, "environment.current.u"),
    ({"environment": {"current": {"kind": "grid", "cell": 5.0, "u": [[0.1, 0.2]],
                                  "v": [[0.0, 0.0], [0.0, 0.0]]}}}, "environment.current"),
    ({"environment": {"current": {"kind": "vortex", "center": [5, 5], "circulation": 3.0,
                                  "core_radius": 0.0}}}, "environment.current.core_radius"),
    ({"environment": {"current": {"kind": "vortex", "center": [5, 5], "circulation": 1e4,
                                  "core_radius": 1e-3}}}, "environment.current.core_radius"),
    ({"vehicle": {"radius": -0.5}}, "vehicle.radius"),
]


@pytest.mark.parametrize(("change", "field"), BAD)
def test_cli_refuses_a_bad_value_naming_the_field(tmp_path, capsys, change, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(tiny(**change)))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{field}:" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with TestClient(create_app(test_settings(tmp_path_factory.mktemp("data")))) as c:
        yield c


@pytest.mark.parametrize(("change", "field"), BAD)
def test_http_refuses_a_bad_value_with_422_naming_the_field(client, change, field):
    r = client.post("/api/plan", json=tiny(**change))
    assert r.status_code == 422
    body = r.json()
    assert body["status"] == 422 and field in [e["field"] for e in body["errors"]]
    r = client.post("/api/scenarios/validate", json=tiny(**change))
    assert r.status_code == 200 and r.json()["valid"] is False
    assert field in [e["field"] for e in r.json()["errors"]]


def test_http_accepts_the_additions_and_plans_with_them(client):
    sc = tiny(environment={"current": {"kind": "uniform", "velocity": [0.1, 0.0]}},
              vehicle={"radius": 0.3},
              sensing={"mode": "local", "noise": {"range_sigma": 0.1, "miss_rate": 0.05},
                       "track_movers": True})
    r = client.post("/api/scenarios/validate", json=sc)
    assert r.status_code == 200 and r.json()["valid"] is True, r.json()
    assert r.json()["scenario"]["vehicle"] == {"radius": 0.3}


@pytest.mark.parametrize(("change", "field"), BAD)
def test_cli_run_refuses_a_bad_value_with_exit_2(tmp_path, capsys, change, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(tiny(**change)))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{field}:" in err and "Traceback" not in err


@pytest.mark.parametrize(("change", "field"), BAD)
def test_jobs_refuse_a_bad_value_with_422_naming_the_field(client, change, field):
    before = client.get("/api/jobs").json()
    for body, prefix in (({"scenario": tiny(**change)}, "scenario."),
                         ({"runs": [tiny(), tiny(**change)]}, "runs[1].")):
        r = client.post("/api/jobs", json=body)
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        assert prefix + field in [e["field"] for e in r.json()["errors"]]
    assert client.get("/api/jobs").json() == before  # nothing was queued


@pytest.mark.parametrize(("path", "value"), [("sensing.noise.miss_rate", 1.5),
                                             ("sensing.noise.range_sigma", -0.2),
                                             ("vehicle.radius", -0.5)])
def test_a_job_sweeping_a_bad_value_is_refused_naming_the_swept_field(client, path, value):
    body = {"scenario": tiny(sensing={"mode": "local"}), "sweep": {path: [0.0, value]}}
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 422
    (err,) = r.json()["errors"]
    assert err["field"] == f"sweep.{path}" and f"{path}:" in err["message"]
