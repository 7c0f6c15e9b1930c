"""The "over or around" study (issue 22): its worlds, the 2D slice, the classification
and a report built from the rows."""

import json

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.studies.depth import report, run_study, went_over
from planner.world.geometry import static_union
from planner.worlds.depth import KINDS, over_or_around, slice_at


def test_the_slice_holds_what_crosses_its_depth():
    sc = load_scenario("seamount")
    flat = slice_at(sc, -9.0)
    assert not flat.is_3d and flat.start.x == sc.start.x
    # obstacle 0 spans -20..-8 (kept), the mover -14..-10 moves up but is cut at t = 0
    assert [o.kind for o in flat.obstacles] == ["circle", "raster"]
    u = static_union(flat)
    assert u.contains(np.array([50.0]), np.array([50.0]))[0]  # the summit's cut
    r = 25.0 / np.pi * np.arccos(2 * (-9.0 + 20.0) / 14.0 - 1)  # the bell's radius at -9
    assert u.contains(np.array([50 + r - 0.6]), np.array([50.0]))[0]
    assert not u.contains(np.array([50 + r + 0.6]), np.array([50.0]))[0]


def test_a_path_over_the_cut_is_over_one_beside_it_around():
    flat = slice_at(over_or_around("wall", 0))
    wall = flat.obstacles[0].points
    y_mid = (wall[0][1] + wall[2][1]) / 2
    over = {"trajectory": {"x": [5.0, 50.0, 95.0], "y": [30.0, y_mid, 30.0]}}
    beside = {"trajectory": {"x": [5.0, 50.0, 95.0], "y": [30.0, wall[2][1] + 3, 30.0]}}
    assert went_over(over, flat) and not went_over(beside, flat)


@pytest.mark.parametrize("kind", KINDS)
def test_the_worlds_are_seeded_and_cross_the_route(kind):
    a, b = over_or_around(kind, 3), over_or_around(kind, 3)
    assert a == b and a != over_or_around(kind, 4)
    assert 1.0 <= a.metadata["headroom_m"] <= 7.0
    assert static_union(slice_at(a)).contains(np.array([50.0]), np.array([30.0]))[0] or \
        kind == "mount"


def test_the_report_is_built_from_the_rows(tmp_path):
    summary = run_study(1, tmp_path, workers=1)
    rows = json.loads((tmp_path / "results.json").read_text())
    assert len(rows) == len(KINDS) and {r["went"] for r in rows} <= {"over", "around"}
    k = sum(r["went"] == "over" for r in rows)
    assert summary["all"]["over"] == k and summary["all"]["n"] == len(rows)
    text = (tmp_path / "report.md").read_text()
    assert text == report(summary)
    assert f"{k} of {len(rows)}" in text
    for name in ("over_or_around.png", "gains.png"):
        assert (tmp_path / name).stat().st_size > 10_000
