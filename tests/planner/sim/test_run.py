"""planner/sim/run.py: one run to the end (limits, stats, status), the one sweep expander."""

from __future__ import annotations

import dataclasses

import pytest

from planner.contract.scenario import dumps_scenario, parse_scenario
from planner.sim import run as R
from planner.sim.metrics import Metrics
from tests.helpers.worlds import open_map

WALL = {"kind": "polygon", "points": [[15, 0], [17, 0], [17, 25], [15, 25]]}


def _task(planner="mpc-fmcbf", **kw) -> R.RunTask:
    sc = parse_scenario(open_map(obstacles=[WALL], map={"width": 40, "height": 40,
                                                        "resolution": 1.0}))
    return R.RunTask(dumps_scenario(sc), planner, **kw)


def test_a_run_to_the_end_reaches_the_goal_and_leads_with_its_labels():
    row = R.run_to_end(_task(params={"gamma": 0.1}, labels={"group": "a"}))
    assert list(row)[:5] == ["group", "scenario", "seed", "planner", "params"]
    assert row["status"] == "reached" and row["reached"] and not row["collided"]
    assert row["params"] == {"gamma": 0.1} and row["scenario"] == "test"
    assert "trajectory" not in row
    # the MPC's stats: the barrier band over its field rebuilds (global sensing: one)
    assert row["planner_stats"]["field_rebuilds"] == 1
    assert row["planner_stats"]["d_clip"]["first"] == row["planner_stats"]["d_clip"]["last"] > 0


def test_every_metric_reaches_the_row_through_metrics_to_dict(monkeypatch):
    names = {f.name for f in dataclasses.fields(Metrics)}
    row = R.run_to_end(_task("astar", keep_trajectory=True))
    assert names <= set(row)
    assert set(row["trajectory"]) == {"t", "x", "y", "heading", "u", "r"}
    assert row["planner_stats"]["plans"] >= 1  # a HasStats planner's figures
    monkeypatch.setattr(Metrics, "to_dict",
                        lambda self: {**dataclasses.asdict(self), "new_metric": 7})
    assert R.run_to_end(_task("astar"))["new_metric"] == 7


def test_the_wall_limit_stops_a_run_with_status_wall_timeout():
    # a route of ~560 m: longer than 0.05 s of wall clock even with the compiled kernel
    sc = parse_scenario(open_map(map={"width": 400.0, "height": 400.0, "resolution": 2.0},
                                 goal={"x": 395.0, "y": 395.0, "tolerance": 1.0},
                                 simulation={"max_time": 600.0}))
    row = R.run_to_end(R.RunTask(dumps_scenario(sc), "mpc-fmcbf", wall_limit_s=0.05))
    assert row["status"] == "wall-timeout" and not row["reached"]
    assert 0 < row["travel_time"] < 200  # stopped well before the ~280 s the route takes


def test_should_stop_cancels_a_run_between_steps():
    steps = []
    row = R.run_to_end(_task(), progress=lambda sim, rec: steps.append(rec.k),
                       should_stop=lambda: len(steps) >= 5)
    assert row["status"] == "cancelled" and row["steps"] == 5 == len(steps)


def test_the_step_bound_stops_a_run_that_does_not_end(monkeypatch):
    from planner.sim.simulation import Simulation

    monkeypatch.setattr(Simulation, "step_bound", lambda sim: 3)
    row = R.run_to_end(_task())
    assert row["status"] == "step-limit" and row["steps"] == 3


def test_the_step_bound_is_what_max_time_allows():
    sim = R.open_run(_task())
    assert sim.step_bound() == round(120.0 / 0.1) + 1


def test_a_sweep_expands_each_planner_over_the_values_it_has():
    sc = parse_scenario(open_map())
    worlds = R.with_seeds(sc, [0, 1])
    tasks = R.sweep(worlds, ["mpc-fmcbf", "astar"], {"gamma": [0.1, 0.2]})
    assert [(t.planner, dict(t.params)) for t in tasks] == [
        ("mpc-fmcbf", {"gamma": 0.1}), ("mpc-fmcbf", {"gamma": 0.1}),
        ("mpc-fmcbf", {"gamma": 0.2}), ("mpc-fmcbf", {"gamma": 0.2}),
        ("astar", {}), ("astar", {})]
    assert [t.labels for t in tasks[:2]] == [{"gamma": 0.1}] * 2
    assert tasks[0].scenario_json != tasks[1].scenario_json  # seeds 0 and 1


@pytest.mark.parametrize(("planners", "grid", "field"), [
    (["warp-drive"], {}, "planners[0]"),
    (["mpc-fmcbf"], {"gama": [0.1]}, "sweep.gama"),
    (["mpc-fmcbf"], {"gamma": [0.1, 7.0]}, "sweep.gamma"),
    (["astar"], {"gamma": [0.1]}, "sweep.gamma"),
])
def test_a_bad_sweep_is_refused_naming_the_field(planners, grid, field):
    with pytest.raises(R.SweepError) as err:
        R.sweep([parse_scenario(open_map())], planners, grid)
    assert err.value.errors[0][0] == field


def test_a_sweep_over_the_cap_is_refused_before_it_runs():
    with pytest.raises(R.SweepError) as err:
        R.sweep([parse_scenario(open_map())], None, {"gamma": [0.1, 0.2, 0.3]}, max_runs=2)
    assert err.value.runs == 3
