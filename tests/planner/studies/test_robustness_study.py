"""The robustness study's worlds, settings and summary (the study itself runs in
docs/robustness/, `auv-sandbox study robustness --quick`)."""

import json
import math

import pytest

from planner.cli import main
from planner.contract.scenario import parse_scenario
from planner.studies.robustness import (
    MODERATE,
    Setting,
    figure,
    markdown,
    settings,
    summarise,
    tasks,
    world,
    write_outputs,
)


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


def _rows(setting: str, runs) -> list[dict]:
    return [{"setting": setting, "factor": "f", "level": "l", "current_aware": True,
             "planner": "mpc-fmcbf", "world": w, "reached": r, "collided": c,
             "min_clearance": m, "status": "reached" if r else "collided",
             "path_length": length, "field_updates": 10, "mover_velocity_error": None}
            for w, (r, c, m, length) in enumerate(runs)]


def test_summary_counts_collisions_as_zero_clearance():
    (s,) = summarise(_rows("paper", [(True, False, 1.0, 70.0), (True, False, 2.0, 71.0),
                                     (False, True, 0.0, 40.0)]))
    assert s["n"] == 3 and s["success"][0] == pytest.approx(2 / 3)
    assert s["collisions"][0] == pytest.approx(1 / 3)
    assert s["clearance"][0] == pytest.approx(1.0)


def test_summary_pairs_each_setting_with_the_paper_on_the_same_worlds():
    paper = _rows("paper", [(True, False, 1.0, 70.0), (True, False, 2.0, 71.0),
                            (True, False, 3.0, 72.0)])
    noisy = _rows("noise moderate", [(True, False, 1.0, 70.0), (True, False, 2.5, 71.2),
                                     (False, True, 0.0, 40.0)])
    _, s = summarise(paper + noisy)
    assert s["setting"] == "noise moderate" and s["paths_changed"] == 2
    assert s["clearance_vs_paper"][0] == pytest.approx((0 + 0.5 - 3.0) / 3)
    md = markdown([s], 3)
    assert "| 2 of 3 |" in md


def test_a_bad_world_count_exits_2(capsys):
    assert main(["study", "robustness", "--worlds", "0"]) == 2
    assert "--worlds" in capsys.readouterr().err


def _row(name: str, seed: int = 0, planner: str = "mpc-fmcbf") -> dict:
    from planner.sim.run import run_to_end

    (task,) = [t for t in tasks(seed + 1, seed)
               if t.labels["setting"] == name and t.planner == planner]
    return run_to_end(task)


def test_a_noisy_setting_reaches_the_run_and_changes_its_map_and_its_path():
    """The study's noise is applied (the generated worlds sense locally, so the known
    map is the evidence map): more field updates and a different path than the paper's
    setting on the same world, though the closest approach (to a mover) may be equal."""
    paper, noisy = _row("paper"), _row("noise moderate")
    assert parse_scenario(world(0, Setting("n", "noise", "m", noise=MODERATE))).sensing.mode \
        == "local"
    assert noisy["field_updates"] > paper["field_updates"]
    assert noisy["path_length"] != paper["path_length"]
    assert paper["mover_velocity_error"] is None and noisy["mover_velocity_error"] is None


def test_the_tracking_error_is_measured_and_grows_with_the_noise():
    exact, noisy = _row("tracking"), _row("tracking noise moderate")
    e0, e1 = exact["mover_velocity_error"], noisy["mover_velocity_error"]
    assert 0 < e0["median"] < 1e-3  # exact detections: the filter's own lag only
    assert 1e-3 < e1["median"] < 0.05 and e1["max"] >= e1["median"]
    assert noisy["path_length"] != exact["path_length"]


def test_a_study_cut_short_writes_whole_worlds_labelled_with_their_number(tmp_path):
    rows = [{"setting": s.name, "factor": s.factor, "level": s.level,
             "current_aware": True, "planner": p, "world": w, "reached": True,
             "collided": False, "min_clearance": 1.0, "status": "reached",
             "path_length": 70.0, "field_updates": 10, "mover_velocity_error": None}
            for w in (0, 1) for s in settings() for p in ("mpc-fmcbf", "mpc-apfcbf")]
    summary, n = write_outputs(rows[:-1], tmp_path)  # world 1 lacks its last run
    last = settings()[-1].name
    assert n == 1 and {s["setting"]: s["n"] for s in summary}[last] == 1
    assert {s["n"] for s in summary if s["setting"] != last} == {2}
    md = (tmp_path / "summary.md").read_text()
    assert md.startswith("Robustness study, 1 to 2 (column n) generated")
    assert len(json.loads((tmp_path / "results.json").read_text())) == len(rows) - 2
    summary, n = write_outputs(rows[: len(rows) // 2], tmp_path)  # one whole world
    assert n == 1 and {s["n"] for s in summary} == {1}
    assert (tmp_path / "summary.md").read_text().startswith("Robustness study, 1 generated")


def test_the_figure_takes_a_rate_whose_interval_rounds_inside_it(tmp_path):
    """Wilson's upper end for 4 of 4 is 0.9999999999999999: a study stopped here once."""
    rows = [{"setting": "paper", "factor": "baseline", "level": "paper",
             "current_aware": True, "planner": "mpc-fmcbf", "world": w, "reached": True,
             "collided": False, "min_clearance": 1.0 + w, "status": "reached",
             "path_length": 70.0, "field_updates": 10, "mover_velocity_error": None}
            for w in range(4)]
    summary = summarise(rows)
    assert summary[0]["success"][2] < summary[0]["success"][0]
    figure(summary, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 10_000
