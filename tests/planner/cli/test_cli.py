"""The auv-sandbox command: output, files written, exit codes."""

import json
import subprocess
import sys

import pytest

from planner.cli import main
from planner.contract.scenario import load_scenario
from tests.helpers.worlds import open_map


def test_run_json_prints_one_metrics_object(capsys):
    assert main(["run", "convergence", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    m = json.loads(out[0])
    assert m["reached"] is True and m["planner"] == "mpc-fmcbf"


def test_run_out_writes_trajectory_and_figure(tmp_path, capsys):
    scen = tmp_path / "w.json"
    scen.write_text(json.dumps(open_map()))
    assert main(["run", str(scen), "--out", str(tmp_path / "o"), "--param", "gamma=0.1"]) == 0
    tr = json.loads((tmp_path / "o" / "trajectory.json").read_text())
    assert set(tr) == {"t", "x", "y", "heading", "u", "r"}
    png = (tmp_path / "o" / "run.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    # the status line (every metric's name, "reached" too, is printed whatever happened)
    assert capsys.readouterr().out.splitlines()[0] == "test: reached"
    row = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert row["params"] == {"gamma": 0.1} and row["status"] == "reached"


def test_run_stops_at_its_wall_limit_and_says_so(tmp_path, capsys):
    scen = tmp_path / "w.json"
    # a route of ~560 m: longer than 0.05 s of wall clock even with the compiled kernel
    scen.write_text(json.dumps(open_map(map={"width": 400.0, "height": 400.0, "resolution": 2.0},
                                        goal={"x": 395.0, "y": 395.0, "tolerance": 1.0},
                                        simulation={"max_time": 600.0})))
    assert main(["run", str(scen), "--json", "--wall-limit", "0.05"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["status"] == "wall-timeout" and m["reached"] is False
    assert 0 < m["travel_time"] < 200  # stopped well before the ~280 s the route takes


def test_a_run_that_does_not_reach_exits_zero_and_says_so(tmp_path, capsys):
    scen = tmp_path / "w.json"
    scen.write_text(json.dumps(open_map(simulation={"max_time": 3.0})))
    assert main(["run", str(scen), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["reached"] is False and m["status"] == "timeout"


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "no-such-scenario"], "no-such-scenario"),
        (["run", "convergence", "--param", "wobble=3"], "planner.params.wobble"),
        (["run", "convergence", "--param", "gamma"], "KEY=VALUE"),
        (["run", "convergence", "--param", "horizon=2.5"], "planner.params.horizon"),
        (["run", "convergence", "--planner", "dijkstra"], "dijkstra"),
        (["run", "convergence", "--wall-limit", "-1"], "--wall-limit"),
        (["run", "convergence", "--wall-limit", "soon"], "--wall-limit"),
    ],
)
def test_bad_input_exits_2_naming_the_problem(argv, needle, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusals exit 2 as well
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_validate_reports_the_field(tmp_path, capsys):
    bad = open_map(obstacles=[{"kind": "circle", "center": [20, 20], "radius": -1}])
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(bad))
    assert main(["validate", str(f)]) == 2
    assert "obstacles[0].radius" in capsys.readouterr().err
    good = tmp_path / "good.json"
    good.write_text(json.dumps(open_map()))
    assert main(["validate", str(good)]) == 0


def test_scenarios_lists_the_bundled_ones(capsys):
    assert main(["scenarios", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)}
    assert {"convergence", "narrow-waterway", "moving-obstacles", "coastal"} <= names


def test_python_dash_m_planner_works():
    out = subprocess.run([sys.executable, "-m", "planner", "validate", "coastal"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "coastal" in out.stdout
    assert load_scenario("coastal").name == "coastal"


def test_cli_wall_limit_default_is_the_library_s():
    """The CLI states the run's wall limit without importing the library at start."""
    from planner import cli
    from planner.sim import run

    assert cli.WALL_LIMIT_S == run.WALL_LIMIT_S


HEAVY = ("numpy", "pydantic", "shapely", "scipy", "casadi", "matplotlib", "numba",
         "planner.worlds.generate", "planner.contract.scenario")


def _loaded_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "; import sys; print(' '.join("
                          "sorted(sys.modules)))"], capture_output=True, text=True, check=True,
                         timeout=60)
    return set(out.stdout.split()) & set(HEAVY)


def test_help_builds_its_parser_without_the_library():
    """`auv-sandbox --help` (every command's help: generate's kinds, sweep's generators)
    answers without importing numpy, pydantic, the generators or any solver."""
    assert _loaded_after("from planner.cli import build_parser; build_parser()") == set()


def test_run_loads_no_solver_plot_or_statistics_library_before_its_first_step():
    """`auv-sandbox run` up to its first step: no casadi, matplotlib, scipy (filterpy's
    scipy.stats is loaded by the first tracked mover only) or numba (the first
    compiled step)."""
    got = _loaded_after(
        "from planner.sim.run import RunTask, open_run; from planner.contract.scenario import "
        "load_scenario, dumps_scenario; open_run(RunTask(dumps_scenario("
        "load_scenario('moving-obstacles')), None, {}))")
    assert got == {"numpy", "pydantic", "shapely", "planner.contract.scenario"}


def test_generator_kinds_named_for_the_help_are_the_generators():
    from planner.sim.bounds import GENERATOR_KINDS
    from planner.worlds.generate import GENERATORS

    assert tuple(GENERATORS) == GENERATOR_KINDS
