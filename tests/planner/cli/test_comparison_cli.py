"""compare, sweep, generate and import-map on the command line; bad input exits 2."""

from __future__ import annotations

import csv
import json

import pytest

from planner.cli import main
from planner.contract.scenario import dumps_scenario, load_scenario, save_scenario
from planner.studies.compare import Task, deterministic, run_tasks
from planner.worlds.generate import has_path
from tests.helpers.worlds import WALLS, small


@pytest.fixture
def small_file(tmp_path):
    path = tmp_path / "small.json"
    save_scenario(small(WALLS, max_time=60.0), path)
    return str(path)


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_compare_prints_one_row_per_planner_with_every_metric(small_file, capsys, tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", small_file, "--planners", "astar,fmm,mpc-fmcbf", "--json",
                 "--out", str(out), "--no-progress"]) == 0
    rows = _json(capsys)
    assert [r["planner"] for r in rows] == ["astar", "fmm", "mpc-fmcbf"]
    for r in rows:
        for k in ("reached", "collided", "min_clearance", "path_length", "travel_time",
                  "steps", "step_time_ms", "infeasible_steps", "planner"):
            assert k in r
    assert (out / "paths.png").stat().st_size > 1000
    assert len(json.loads((out / "compare.json").read_text())) == 3
    with (out / "compare.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 3


def test_compare_table_lists_the_planners(small_file, capsys):
    assert main(["compare", small_file, "--planners", "astar,fmm", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "min_clearance" in text and "astar" in text and "fmm" in text


def test_sweep_writes_rows_and_a_plot(small_file, capsys, tmp_path):
    out = tmp_path / "sw"
    assert main(["sweep", small_file, "--param", "gamma=0.035,0.35", "--param", "u_max=1.5,2",
                 "--workers", "2", "--json", "--out", str(out), "--no-progress"]) == 0
    rows = _json(capsys)
    assert [(r["gamma"], r["u_max"]) for r in rows] == [
        (0.035, 1.5), (0.035, 2), (0.35, 1.5), (0.35, 2)]
    assert (out / "sweep.png").exists() and (out / "sweep.csv").exists()


def test_sweep_gives_the_same_numbers_on_one_and_two_workers():
    sc = dumps_scenario(small(WALLS, mode="local", max_time=60.0))
    tasks = [Task(sc, p, params) for p, params in (
        ("mpc-fmcbf", {"gamma": 0.035}), ("mpc-apfcbf", {}), ("mpc-dc", {}),
        ("astar", {}), ("qlearning", {"episodes": 300}), ("mpc-fmcbf", {"gamma": 0.35}))]
    one = [deterministic(r) for r in run_tasks(tasks, workers=1)]
    two = [deterministic(r) for r in run_tasks(tasks, workers=2)]
    rev = [deterministic(r) for r in run_tasks(tasks[::-1], workers=2)][::-1]
    assert one == two == rev


def test_seed_sweep_reports_mean_and_interval_per_planner(capsys):
    assert main(["sweep", "--seeds", "0..1", "--generator", "islands", "--size", "30",
                 "--resolution", "1", "--planners", "astar,fmm", "--json",
                 "--no-progress", "--workers", "1"]) == 0
    summary = _json(capsys)
    assert {s["group"] for s in summary} == {"astar", "fmm"}
    for s in summary:
        assert s["runs"] == 2
        mean, lo, hi = s["path_length"]
        assert lo <= mean <= hi


@pytest.mark.parametrize("kind", ["islands", "channels", "maze", "crossing"])
def test_generate_is_seeded_and_always_solvable(kind, tmp_path, capsys):
    files = []
    for k in range(2):
        path = tmp_path / f"{kind}-{k}.json"
        assert main(["generate", kind, "--seed", "5", "--out", str(path)]) == 0
        files.append(path.read_text())
    assert files[0] == files[1]
    sc = load_scenario(tmp_path / f"{kind}-0.json")
    assert has_path(sc)
    capsys.readouterr()
    assert main(["generate", kind, "--seed", "6"]) == 0  # no --out: the JSON on stdout
    assert _json(capsys)["metadata"] == _json_meta(kind)


def _json_meta(kind: str) -> dict:
    from planner.worlds.generate import generate

    return generate(kind, 6).metadata


def test_generated_channels_have_the_requested_gap():
    from planner.worlds.generate import channels

    sc = channels(seed=2, gap=2.5, size=40.0, resolution=0.5)
    walls = sorted((o.points for o in sc.obstacles), key=lambda p: (p[0][1], p[0][0]))
    for left, right in zip(walls[::2], walls[1::2], strict=True):
        assert right[0][0] - left[1][0] == pytest.approx(2.5)
    assert has_path(sc)


MAP = """type octile
height 6
width 8
map
........
.@@@@@@.
.@....@.
.@.@@.@.
...@....
@@@@@@@.
"""


def test_import_map_turns_a_movingai_map_into_a_scenario(tmp_path, capsys):
    src = tmp_path / "tiny.map"
    src.write_text(MAP)
    out = tmp_path / "tiny.json"
    assert main(["import-map", str(src), "--cell", "2", "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert (sc.map.width, sc.map.height) == (16.0, 12.0)
    assert sc.obstacles[0].kind == "raster" and sc.obstacles[0].rows[1] == ".######."
    assert has_path(sc)
    assert main(["validate", str(out)]) == 0


BAD = [
    (["compare", "convergence", "--planners", "astar,warp-drive"], "warp-drive"),
    (["compare", "no-such-scenario"], "no-such-scenario"),
    (["sweep", "convergence", "--param", "gamma"], "NAME=V1"),
    (["sweep", "convergence", "--param", "gama=0.1,0.2"], "gama"),
    (["sweep", "convergence", "--param", "gamma=2,3"], "gamma"),
    (["sweep", "convergence"], "--param"),
    (["sweep", "--seeds", "0..3"], "--generator"),
    (["sweep", "--seeds", "9..3", "--generator", "maze"], "--seeds"),
    (["sweep", "--seeds", "0..5000", "--generator", "maze"], "cap"),
    (["generate", "volcano", "--seed", "1"], "volcano"),
    (["generate", "channels", "--gap", "-1"], "--gap"),
    (["sweep", "convergence", "--param", "gamma=0.1", "--workers", "0"], "--workers"),
]


@pytest.mark.parametrize("argv, needle", BAD)
def test_bad_input_exits_2_naming_the_problem(argv, needle, capsys):
    assert main(argv + ["--no-progress"] if argv[0] != "generate" else argv) == 2
    assert needle in capsys.readouterr().err


@pytest.mark.parametrize("text, needle", [
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "line 6"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", "unknown characters"),
    ("type octile\nwidth 3\nmap\n...\n", "height"),
    ("hello\n", "line 1"),
])
def test_import_map_refuses_a_broken_file(tmp_path, capsys, text, needle):
    src = tmp_path / "bad.map"
    src.write_text(text)
    assert main(["import-map", str(src), "--cell", "1"]) == 2
    assert needle in capsys.readouterr().err
    assert main(["import-map", str(src), "--cell", "0"]) == 2


def test_existing_commands_still_work(capsys):
    assert main(["scenarios"]) == 0
    assert "coastal" in capsys.readouterr().out
    assert main(["run", "convergence", "--planner", "astar", "--json", "--no-progress"]) == 0
    assert _json(capsys)["reached"] is True


@pytest.mark.parametrize("seed", ["-3", "4294967296"])
def test_generate_refuses_a_seed_out_of_range(seed, tmp_path, capsys):
    assert main(["generate", "crossing", "--seed", seed, "--out", str(tmp_path / "w.json")]) == 2
    err = capsys.readouterr().err
    assert "--seed: must be an integer in 0..4294967295" in err and "Traceback" not in err
    assert not (tmp_path / "w.json").exists()
