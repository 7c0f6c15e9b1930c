"""Sweeps over the new scenario fields: dotted scenario paths in the sweep grid, in the
library expander and through a REST job."""

import pytest

from planner.contract.scenario import loads_scenario, parse_scenario
from planner.sim.run import SweepError, sweep
from tests.helpers.rest import tiny, wait_job

CURRENT = {"environment": {"current": {"kind": "uniform", "velocity": [0.0, 0.0]}}}


def test_the_expander_varies_a_scenario_path_and_labels_the_rows():
    sc = parse_scenario(tiny(**CURRENT))
    tasks = sweep([sc], ["mpc-fmcbf"], {"environment.current.velocity": [[0.0, 0.0],
                                                                          [0.2, -0.1]],
                                        "k_sigma": [0.0, 2.0]})
    assert len(tasks) == 4
    got = [(t.labels["environment.current.velocity"], t.labels["k_sigma"]) for t in tasks]
    assert got == [([0.0, 0.0], 0.0), ([0.2, -0.1], 0.0), ([0.0, 0.0], 2.0),
                   ([0.2, -0.1], 2.0)]
    world = loads_scenario(tasks[1].scenario_json)
    assert world.environment.current.velocity == (0.2, -0.1)
    assert dict(tasks[1].params) == {"k_sigma": 0.0}


def test_a_value_the_contract_refuses_names_the_swept_path():
    sc = parse_scenario(tiny())
    with pytest.raises(SweepError) as exc:
        sweep([sc], None, {"sensing.noise.miss_rate": [0.05, 1.5]})
    assert exc.value.errors[0][0] == "sweep.sensing.noise.miss_rate"
    assert "less than or equal to 1" in exc.value.errors[0][1]


def test_a_rest_job_sweeps_the_current_and_the_noise(client):
    body = {"scenario": tiny(**CURRENT), "planners": ["mpc-fmcbf"],
            "sweep": {"environment.current.velocity": [[0.0, 0.0], [0.2, 0.0]],
                      "sensing.noise.range_sigma": [0.1]}}
    r = client.post("/api/jobs", json=body)
    assert r.status_code == 202, r.text
    job = wait_job(client, r.json()["id"], timeout=120)
    assert job["status"] == "succeeded", job
    rows = [run["metrics"] for run in job["results"]]
    assert len(rows) == 2 and all(row["status"] == "reached" for row in rows)
    assert rows[0]["path_length"] != rows[1]["path_length"]  # the current acted
    bad = client.post("/api/jobs", json={**body, "sweep": {"vehicle.radius": [-1.0]}})
    assert bad.status_code == 422
    assert bad.json()["errors"][0]["field"] == "sweep.vehicle.radius"
