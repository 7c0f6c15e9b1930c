"""Types are strict everywhere (issue 20, point 8): a string or a boolean where a number
belongs is refused naming the field, never coerced and stored."""

from __future__ import annotations

import pytest

from planner.worlds import coast
from tests.helpers.rest import tiny

KORNATI = [15.0, 43.5, 15.7, 44.1]


def _refused(r, *fields: str) -> None:
    assert r.status_code == 422, r.text
    assert [e["field"] for e in r.json()["errors"]] == list(fields), r.json()


def test_seeds_must_be_integers(client):
    _refused(client.post("/api/jobs", json={"scenario": tiny(), "seeds": ["7", True]}),
             "seeds[0]", "seeds[1]")
    _refused(client.post("/api/jobs", json={"scenario": tiny(), "seeds": [1.0]}), "seeds[0]")
    assert client.get("/api/jobs").json()["total"] == 0


@pytest.mark.parametrize("value", [True, 1.0, "1"])
def test_the_scenario_format_is_the_integer_1(client, value):
    _refused(client.post("/api/plan", json=tiny(format=value)), "format")
    _refused(client.post("/api/jobs", json={"runs": [tiny(format=value)]}), "runs[0].format")


@pytest.mark.parametrize("value", ["5", True])
def test_fields_time_is_a_number(client, value):
    _refused(client.post("/api/fields", json={"scenario": tiny(), "t": value}), "t")


@pytest.mark.parametrize("body, field", [
    ({"bbox": ["15", 43.5, 15.7, 44.1]}, "bbox[0]"),
    ({"bbox": KORNATI, "resolution": True}, "resolution"),
    ({"bbox": KORNATI, "size": "100"}, "size"),
    ({"bbox": KORNATI, "cell": "2"}, "cell"),
    ({"bbox": KORNATI, "clearance": False}, "clearance"),
    ({"bbox": KORNATI, "start": ["1", 2.0]}, "start[0]"),
])
def test_the_coast_form_takes_numbers_only(client, monkeypatch, body, field):
    monkeypatch.setattr(coast, "landmask", lambda progress=None: pytest.fail("mask loaded"))
    _refused(client.post("/api/scenarios/coast", json=body), field)


def test_sweeps_of_scenario_fields_are_strict(client):
    for path, value in (("obstacles[0].radius", "3"), ("simulation.seed", True),
                        ("simulation.max_time", "20")):
        _refused(client.post("/api/jobs", json={"scenario": tiny(),
                                                "sweep": {path: [value]}}), f"sweep.{path}")


def test_planner_parameters_are_strict_through_the_planners_own_model(client):
    """The typed parameters of the planners (issue 21) check REST bodies: one checker,
    the planner's params model, for a scenario's planner.params and for sweep values."""
    r = client.post("/api/jobs", json={"scenario": tiny(), "sweep": {"gamma": ["0.2"]}})
    _refused(r, "sweep.gamma")
    assert "valid number" in r.json()["detail"]
    bad = tiny(planner={"name": "mpc-fmcbf", "params": {"gamma": "0.2", "horizon": 20}})
    _refused(client.post("/api/jobs", json={"scenario": bad}), "scenario.planner.params.gamma")
    _refused(client.post("/api/plan", json=bad), "planner.params.gamma")
    bad = tiny(planner={"name": "mpc-fmcbf", "params": {"horizon": "20"}})
    _refused(client.post("/api/jobs", json={"runs": [bad]}), "runs[0].planner.params.horizon")
    r = client.post("/api/jobs", json={"scenario": tiny(), "sweep": {"gamma": [0.2, 1]}})
    assert r.status_code == 202, r.text  # numbers stay numbers, integers included
    client.delete(f"/api/jobs/{r.json()['id']}")
    assert client.get("/api/jobs").json()["total"] == 1
