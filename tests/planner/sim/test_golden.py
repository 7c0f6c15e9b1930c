"""Every bundled 2D world runs to the same trajectory, to the bit, as the stored digests
(tests/golden/trajectories.json): refactors and the 3D work must leave 2D runs alone."""

from __future__ import annotations

import json

import pytest

from tests.helpers.golden import CASES, GOLDEN, compute, digest

STORED = json.loads(GOLDEN.read_text())


def test_every_case_has_a_stored_digest():
    assert sorted(STORED) == sorted(f"{n}/{p}" for n, p in CASES)


@pytest.mark.parametrize("name", ["convergence", "narrow-waterway", "moving-obstacles",
                                  "coastal"])
def test_bundled_world_with_mpc_fmcbf_is_unchanged(name, bundled_runs):
    assert digest(bundled_runs[name]) == STORED[f"{name}/mpc-fmcbf"]


@pytest.mark.parametrize("case", [c for c in CASES if c[1] != "mpc-fmcbf"
                                  or c[0] == "archipelago-500m"], ids="/".join)
def test_other_runs_are_unchanged(case):
    name, planner = case
    assert compute(name, planner) == STORED[f"{name}/{planner}"]
