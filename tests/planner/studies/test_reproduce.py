"""The reproduction's sensitivity machinery: verdicts from constructed rows, the
matrix's shared runs, d_clip from the runs, and the report on a reduced matrix."""

from __future__ import annotations

import json

import pytest

from planner.studies import compare as C
from planner.studies import report as R
from planner.studies import sensitivity as S
from planner.studies import verdict as V
from planner.studies.reproduce import Plan, reproduce, rerender


def _rows(clearances: list[float], reached: bool = True) -> list[dict]:
    return [{"seed": i, "reached": reached, "collided": False, "min_clearance": c}
            for i, c in enumerate(clearances)]


def test_paired_difference_holds_fails_and_ties():
    a = _rows([1.0, 1.1, 0.9, 1.05])
    assert V.paired(a, _rows([0.5, 0.6, 0.4, 0.55]), 1).state == "holds"
    assert V.paired(a, _rows([1.5, 1.6, 1.4, 1.55]), 1).state == "fails"
    assert V.paired(a, _rows([1.2, 0.9, 1.1, 0.85]), 1).state == "tie"


def test_the_clearance_view_compares_only_the_worlds_both_succeeded_on():
    a = _rows([0.3, 0.3, 0.4])
    b = [{"seed": 0, "reached": False, "collided": True, "min_clearance": 0.0},
         {"seed": 1, "reached": False, "collided": False, "min_clearance": 2.0},
         {"seed": 2, "reached": True, "collided": False, "min_clearance": 0.1}]
    p = V.paired(a, b, "x")
    assert p.n == 1 and p.diff == pytest.approx(0.3)  # the collision and the stall drop out
    assert V.single(a[0], b[1], "x").state == "n/a"
    assert V.single(a[0], b[2], "x", tie=0.25).state == "tie"  # within the noise margin
    assert V.single(a[0], b[2], "x", tie=0.1).state == "holds"


def test_an_ordering_that_flips_is_reported_with_its_parameter_and_threshold():
    # FMCBF keeps 1.0 m on every world; APF keeps 0.5 m at rho0 = 0.5, 0.9 at 1.0, 1.6 at 2.5
    fm = _rows([1.0, 1.02, 0.98, 1.0, 1.01])
    pts = [V.paired(fm, _rows([c + e for e in (0, 0.01, -0.01, 0.0, 0.005)]), v)
           for v, c in ((0.5, 0.5), (1.0, 0.9), (2.5, 1.6))]
    assert [p.state for p in pts] == ["holds", "holds", "fails"]
    v = V.verdict("rho0", pts, " m")
    assert v.state == "depends"
    assert "holds at rho0 = 1 m, fails at 2.5 m" in v.text
    # the mean difference goes +0.101 -> -0.599 between 1.0 and 2.5: zero at 1.216
    assert "rho0 ~ 1.22 m" in v.text
    assert V.overall(pts[0], [v]).startswith("holds at the defaults; depends on rho0")


def test_orderings_that_never_flip_hold_or_fail_at_every_value():
    fm = _rows([1.0, 1.1, 0.9])
    holds = [V.paired(fm, _rows([0.2, 0.3, 0.1]), g) for g in (0.035, 0.15, 0.35)]
    fails = [V.paired(fm, _rows([2.0, 2.1, 1.9]), g) for g in (0.035, 0.15, 0.35)]
    assert V.verdict("gamma", holds).state == "holds"
    assert V.verdict("gamma", fails).state == "fails"
    assert V.overall(holds[0], [V.verdict("gamma", holds)]) == "holds"
    single = [V.single({"reached": True, "collided": False, "min_clearance": 0.3},
                       {"reached": True, "collided": False, "min_clearance": c}, v, tie=0.01)
              for v, c in (("static", 0.305), ("translate", 0.1))]
    assert [p.state for p in single] == ["tie", "holds"]
    assert V.verdict("moving_prediction", single).text == \
        "depends on moving_prediction: tie at moving_prediction = static, holds at translate"


def test_gamma_match_interpolates_and_says_when_there_is_no_crossing():
    g = (0.035, 0.07, 0.15, 0.35)
    assert V.interpolate_to(g, [1.2, 1.0, 0.6, 0.4], 0.8) == pytest.approx(0.11)
    assert "gamma ~ 0.11" in R.gamma_match(0.8, g, [1.2, 1.0, 0.6, 0.4])
    assert "stays above 0.30 m" in R.gamma_match(0.3, g, [1.2, 1.0, 0.6, 0.4])
    c0, c1, rms = R.fit_offset([0.035, 0.15, 0.35], [0.17 + 0.011 / x for x in
                                                     (0.035, 0.15, 0.35)])
    assert (c0, c1) == (pytest.approx(0.17), pytest.approx(0.011)) and rms < 1e-9


def test_a_sweeps_default_value_shares_the_base_run():
    from planner.worlds.generate import generate

    m = S.Matrix()
    sw = [S.Sweep("rho0", (S.CELL, 1.0, 2.5), ("mpc-apfcbf",), " m")]
    gs = S.GeneratedStudy(("channels",), (0, 1), sw, gen_options={"size": 24.0,
                                                                 "resolution": 1.0})
    gs.build(m, generate)
    # per world: 3 base runs, APF at 1 m and 2.5 m; 1 cell is APF's default rho0
    assert len(m.tasks) == 2 * 5
    assert gs.keys[("channels", "rho0", S.CELL, "mpc-apfcbf", 0)] == \
        gs.keys[("channels", "base", None, "mpc-apfcbf", 0)]
    assert m.tasks[gs.keys[("channels", "rho0", 2.5, "mpc-apfcbf", 0)]].params == \
        {"rho0": 2.5}


def test_d_clip_comes_from_the_runs_and_shrinks_as_the_sonar_reveals_walls(walled_world):
    from planner.contract.scenario import dumps_scenario

    row = C.run_task(C.Task(dumps_scenario(walled_world), "mpc-fmcbf"))
    d = row["planner_stats"]["d_clip"]
    assert row["planner_stats"]["field_rebuilds"] >= 2
    assert d["first"] == d["max"] > d["last"] == d["min"]


def test_report_on_a_reduced_matrix(tmp_path):
    sweeps = S.default_sweeps()
    plan = Plan(seeds=(0, 1), kinds=("channels",), sweeps=[sweeps[0], sweeps[1]],
                gen_options={"size": 24.0, "resolution": 1.0}, crossing=False,
                bundled=False, figures=False, noise_seeds=1, extra_planners=("astar",),
                fronts=False)
    text = reproduce(tmp_path, workers=1, plan=plan).read_text()
    assert "| channels: FMCBF clearance > APF | - |" in text
    assert "| channels: FMCBF clearance > DC | - |" in text
    assert "### Sensitivity: rho0" in text and "| channels | 1 cell (1 m) |" in text
    assert "- channels: " in text  # the gamma match line
    for sentence in ("why", "Khatib", "overhang"):  # no pre-written explanation
        assert sentence not in text
    res = json.loads((tmp_path / "results.json").read_text())
    # per world: 3 MPCs + A*, APF at rho0 1 and 2.5, DC at tiles 1 cell and 4, APF's gamma
    # match at 0.07, 0.15, 0.35; on world 0 the three MPCs again with CasADi
    assert res["plan"]["seeds"] == [0, 1] and len(res["runs"]) == 2 * (4 + 2 + 2 + 3) + 3
    assert res["cpu_s"] > 0 and res["workers"] == 1 and res["machine"]["cpus"] >= 1
    assert res["loads"] and "1-min load average" in text
    assert "Total CPU" in text and "## What the study cost" in text
    # the verdicts: 6 pairs of 4 planners x 4 criteria, Holm over the 24
    assert "Holm's correction runs over the whole family (24 tests)" in text
    assert text.count("| channels (2 worlds) |") == 6
    assert "## Solver noise: the practical margins" in text
    # the report again from results.json alone: the same text, byte for byte
    again = rerender(tmp_path / "again", tmp_path / "results.json", workers=1, plan=plan)
    assert again.read_text() == text
    # and from the command line, the plan read from results.json
    from planner.cli import main

    assert main(["reproduce", "--rerender", str(tmp_path / "results.json"), "--out",
                 str(tmp_path / "cli"), "--workers", "1"]) == 0
    assert (tmp_path / "cli" / "report.md").read_text() == text


@pytest.mark.parametrize("argv, needle", [
    (["--seeds", "9..1"], "--seeds"),
    (["--workers", "0"], "--workers"),
    (["--rerender", "no-such-results.json"], "--rerender"),
])
def test_reproduce_refuses_bad_input_with_exit_2(tmp_path, capsys, argv, needle):
    from planner.cli import main

    assert main(["reproduce", "--out", str(tmp_path), "--quick", "--no-progress", *argv]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "report.md").exists()


def _fake_rows(tasks):
    """Deterministic stand-in rows: clearance from the task's planner and params, so
    the whole report (bundled scenarios included) is built without a simulation."""
    import zlib

    from planner.contract.scenario import loads_scenario

    out = []
    for t in tasks:
        sc = loads_scenario(t.scenario_json)
        h = zlib.crc32(f"{t.planner}{sorted(t.params.items())}{sc.map.resolution}".encode())
        c = 0.2 + (h % 1000) / 1000
        out.append({**t.labels, "scenario": sc.name, "planner": t.planner, "params": t.params,
                    "status": "reached", "reached": True, "collided": False,
                    "min_clearance": c, "path_length": 100.0 + c, "travel_time": 60.0 + c,
                    "infeasible_steps": 0, "step_time_ms": {"median": 1.0},
                    "planner_stats": {"field_rebuilds": 3,
                                      "d_clip": {"first": 9.0, "last": 4.0, "min": 4.0,
                                                 "max": 9.0}}})
    return out


def test_the_full_report_is_built_from_its_rows_alone(tmp_path, monkeypatch):
    import planner.studies.reproduce as rep

    monkeypatch.setattr(rep, "_runner", lambda workers, show: (_fake_rows, None))
    monkeypatch.setattr(rep.B, "convergence", lambda: {
        "metrics": {"status": "reached", "path_length": 60.7}, "straight": 60.6,
        "tc_increases": 0, "steps": 300})
    plan = Plan(seeds=(0, 1), kinds=("channels",), gen_options={"size": 24.0,
                                                              "resolution": 1.0},
                crossing=True, figures=False, jitter=2, noise_seeds=1)
    text = reproduce(tmp_path, workers=1, plan=plan).read_text()
    # the bundled scenarios' pairs over their jittered starts, all six planners on coastal
    assert "| coastal (2 jittered starts) | FMCBF vs Q-learning |" in text
    assert "| moving-obstacles (2 jittered starts) | FMCBF vs APF |" in text
    assert "## Fronts: clearance against travel time" in text
    assert "| channels (2 worlds) | DC | ellipse tile 2 m |" in text
    assert "## The MPC step: what the paper's Table 1 implies" in text
    assert "dt >= 0.120 s for u and dt >= 0.142 s for r" in text  # Table 1's own rows
    for figure in ("The gamma offset", "The paper's MPC-FMCBF clearances",
                   "The paper's moving-obstacle times and clearances"):
        assert any(f"{figure}: {end}" in text
                   for end in ("explained by", "partly explained by", "open ("))
    for o in ("coastal: FMCBF clearance > APF", "coastal: FMCBF clearance > A*",
              "narrow-waterway: FMCBF clearance > DC", "moving-obstacles: FMCBF clearance > APF",
              "narrow-waterway: FMCBF clearance falls as gamma rises",
              "coastal: FMCBF path at most 10 % longer than A*",
              "crossing: FMCBF clearance > APF"):
        assert f"| {o}" in text
    assert "| coastal: mpc-fmcbf | 3 | 9.00 | 4.00 |" in text  # d_clip from planner_stats
    assert "## Crossing movers: `moving_prediction`" in text
    assert "c0 + c1 / gamma" in text and "| paper (MPC-FMCBF) |" in text
    assert "## Moving obstacles: travel time against the paper's" in text
    assert "## Robustness: model error in the plant" in text
    # every section of the report again from results.json alone, byte for byte
    assert rerender(tmp_path / "again", tmp_path / "results.json", workers=1).read_text() \
        == text


def test_runs_stopped_early_are_named_in_the_report():
    rows = {("w/0.5", "mpc-dc", "{}"): {"status": "wall-timeout"},
            ("w/0.5", "mpc-fmcbf", "{}"): {"status": "reached"},
            ("maze/3/0.5", "mpc-dc", '{"tile": 4.0}'): {"status": "stalled"},
            ("maze/4/0.5", "mpc-dc", "{}"): {"status": "stalled"}}
    wall, _, stalled, _ = R.stopped_early(rows, 600.0, 60.0)
    assert wall.startswith("1 of 4 runs stopped at the 600 s wall-clock limit")
    assert "w/0.5 mpc-dc {}" in wall and "mpc-fmcbf" not in wall
    assert stalled.startswith("2 of 4 runs stalled") and "in 60 s of simulated time" in stalled
    assert "maze mpc-dc 2" in stalled
    assert R.stopped_early({("w", "a", "{}"): {"status": "reached"}}, 600.0, 60.0) == []


def test_the_study_runs_longest_first_on_two_workers_by_default(monkeypatch):
    import inspect

    from planner.contract.scenario import dumps_scenario
    from planner.sim import bounds
    from planner.studies.reproduce import reproduce as rep

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    assert bounds.default_workers() == 2
    assert inspect.signature(rep).parameters["workers"].default == 2
    from tests.helpers.worlds import small

    m = S.Matrix()
    big, tiny = small([], size=80.0, res=0.5, goal=(70.0, 70.0)), small([], size=20.0,
                                                                         goal=(15.0, 15.0))
    keys = [m.add("tiny", dumps_scenario(tiny), "mpc-fmcbf", {}, {}),
            m.add("big", dumps_scenario(big), "mpc-fmcbf", {"dt": 0.2}, {}),
            m.add("big", dumps_scenario(big), "mpc-fmcbf", {}, {}),
            m.add("big", dumps_scenario(big), "qlearning", {}, {})]
    assert m.order() == [[keys[3], keys[2], keys[1], keys[0]]]
    monkeypatch.setattr(C, "MAX_RUNS", 2)  # batches dealt round-robin: each longest-first
    assert m.order() == [[keys[3], keys[1]], [keys[2], keys[0]]]
    monkeypatch.undo()
    assert all(t.stall_s == S.STALL_S for t in m.tasks.values())
    seen = []
    m.run(lambda tasks: [seen.append(t.planner) or {"planner": t.planner} for t in tasks])
    assert seen == ["qlearning", "mpc-fmcbf", "mpc-fmcbf", "mpc-fmcbf"]
    assert m[keys[0]] == {"planner": "mpc-fmcbf"}


def test_the_report_names_the_command_that_runs_its_plan_again():
    from planner.studies.reproduce import command

    assert command(Plan()) == "auv-sandbox reproduce --out docs/reproduction"
    assert command(Plan(seeds=tuple(range(20)))) == \
        "auv-sandbox reproduce --seeds 0..19 --out docs/reproduction"
    assert command(Plan.quick()) == "auv-sandbox reproduce --quick --out docs/reproduction"
    assert command(Plan(seeds=(3, 5, 8))) == \
        "auv-sandbox reproduce --seeds 3,5,8 --out docs/reproduction"
    assert command(Plan(seeds=(0, 1), jitter=2)).startswith("# a plan of the Python API")
    assert command(Plan.from_json(Plan.quick().to_json())) == command(Plan.quick())
