"""A sweep of many scenario paths costs one copy of the scenario a variant, not one a path
(issue 20, point 9: 5,000 `metadata.kN` keys took 18 s, each path copying the whole
scenario, which grew with every key)."""

from __future__ import annotations

import copy

from planner.contract import path as scenario_path
from tests.helpers.rest import tiny


class CountingCopy:
    """`copy` as planner.contract.path sees it, counting deep copies of whole scenarios."""

    def __init__(self):
        self.scenarios = 0

    def deepcopy(self, value, memo=None):
        if isinstance(value, dict) and "map" in value and "start" in value:
            self.scenarios += 1
        return copy.deepcopy(value, memo)


def test_a_sweep_of_many_paths_copies_the_scenario_once(client, monkeypatch):
    counting = CountingCopy()
    monkeypatch.setattr(scenario_path, "copy", counting)
    sweep = {f"metadata.k{i}": [i] for i in range(2000)}
    r = client.post("/api/jobs", json={"scenario": tiny(), "sweep": sweep})
    assert r.status_code == 202, r.text
    assert counting.scenarios <= 1
    job_id = r.json()["id"]
    run = client.get(f"/api/jobs/{job_id}/runs/0").json()
    assert run["scenario"]["metadata"] == {f"k{i}": i for i in range(2000)}
    client.delete(f"/api/jobs/{job_id}")
