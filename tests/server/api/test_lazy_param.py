"""MPCParams.arrival_lazy through the REST API: a bad value is a 422 naming the field,
a good one runs."""

from __future__ import annotations

import pytest

from tests.helpers.rest import tiny


@pytest.mark.parametrize("value", ["maybe", 1, None])
def test_plan_refuses_a_bad_arrival_lazy_naming_it(client, value):
    r = client.post("/api/plan", json=tiny(planner={"name": "mpc-fmcbf",
                                                    "params": {"arrival_lazy": value}}))
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["field"] == "planner.params.arrival_lazy"


def test_plan_runs_with_arrival_lazy_on(client):
    r = client.post("/api/plan", json=tiny(planner={"name": "mpc-fmcbf",
                                                    "params": {"arrival_lazy": "on"}}))
    assert r.status_code == 200, r.text
    assert r.json()["metrics"]["reached"] is True
