"""The robustness study's worlds, settings and summary (the study itself runs in
docs/robustness/, `auv-sandbox study robustness --quick`)."""

import math

import pytest

from planner.cli import main
from planner.scenario import parse_scenario
from planner.studies.robustness import Setting, settings, summarise, world


def test_the_current_runs_across_the_route_at_the_setting_speed():
    sc = parse_scenario(world(3, Setting("c", "current", "0.4", current=0.4)))
    vx, vy = sc.environment.current.velocity
    route = (sc.goal.x - sc.start.x, sc.goal.y - sc.start.y)
    assert math.hypot(vx, vy) == pytest.approx(0.4, abs=1e-5)
    assert vx * route[0] + vy * route[1] == pytest.approx(0.0, abs=1e-4)


def test_each_factor_is_moved_alone_and_the_combined_setting_moves_all():
    by = {s.name: s for s in settings()}
    assert by["paper"] == Setting("paper", "baseline", "paper")
    sc = parse_scenario(world(0, by["combined naive"]))
    assert sc.sensing.track_movers and sc.sensing.noise.miss_rate == 0.05
    assert sc.simulation.model_error.mass == 1.3 and sc.environment.current is not None
    assert by["combined naive"].params == {"current_aware": False}
    plain = parse_scenario(world(0, by["tracking"]))
    assert plain.sensing.noise is None and plain.environment.current is None


def test_summary_counts_collisions_as_zero_clearance():
    rows = [{"setting": "paper", "factor": "baseline", "level": "paper",
             "current_aware": True, "planner": "mpc-fmcbf", "reached": r, "collided": c,
             "min_clearance": m, "status": "reached" if r else "collided",
             "mover_velocity_error": None}
            for r, c, m in ((True, False, 1.0), (True, False, 2.0), (False, True, 0.0))]
    (s,) = summarise(rows)
    assert s["n"] == 3 and s["success"][0] == pytest.approx(2 / 3)
    assert s["collisions"][0] == pytest.approx(1 / 3)
    assert s["clearance"][0] == pytest.approx(1.0)


def test_a_bad_world_count_exits_2(capsys):
    assert main(["study", "robustness", "--worlds", "0"]) == 2
    assert "--worlds" in capsys.readouterr().err
