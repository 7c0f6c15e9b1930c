"""The comparison commands of `auv-sandbox`: compare, sweep, generate, import-map and
reproduce (docs/comparison.md). `planner.cli` adds them to its subparsers; bad input
raises `UsageError` (exit code 2, a message that names the problem)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from planner.cli.common import UsageError, load
from planner.sim import bounds


class _OnFirstUse:
    """A module imported on first attribute access: `--help` never loads the library."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        import importlib

        return getattr(importlib.import_module(self._name), attr)


C = _OnFirstUse("planner.studies.compare")


def _usage_error() -> type[UsageError]:
    """UsageError (its old indirection, for commands written against it)."""
    return UsageError


def _bar(total: int, enabled: bool, desc: str):
    if not enabled:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="run", desc=desc, file=sys.stderr)

    def update(done: int, _total: int) -> None:
        bar.n = done
        bar.refresh()

    return update, bar


def _workers(n: int | None) -> int:
    if n is None:
        return bounds.default_workers()
    if not 1 <= n <= bounds.MAX_WORKERS:
        raise UsageError(f"--workers: must be in 1..{bounds.MAX_WORKERS}, got {n}")
    return n


def _planners(spec: str | None) -> list[str]:
    names = [p.strip() for p in (spec or ",".join(bounds.COMPARISON_PLANNERS)).split(",")]
    from planner.planners.base import available

    known = available()
    bad = [p for p in names if p not in known]
    if bad or not names or "" in names:
        raise UsageError(f"--planners: unknown planner(s) {bad or names} "
                             f"(available: {', '.join(known)})")
    return names


def _tasks(worlds, planners, grid, keep_trajectory: bool = False) -> list:
    """The sweep's runs (planner/sim/run.py's one expander); a bad one exits 2 naming it."""
    from planner.sim.run import SweepError, sweep

    try:
        return sweep(worlds, planners, grid, keep_trajectory=keep_trajectory)
    except SweepError as exc:
        raise UsageError("; ".join(f"{_flag(f)}: {m}" for f, m in exc.errors)) from None


def _flag(field: str) -> str:
    """The request field a SweepError names, as the command-line flag that set it."""
    if field.startswith("sweep."):
        return f"--param {field.removeprefix('sweep.')}"
    return {"sweep": "--param"}.get(field, "--planners" if field.startswith("planners")
                                    else field)


def _run(tasks, args, desc: str) -> list[dict[str, Any]]:
    show = sys.stderr.isatty() and not getattr(args, "no_progress", False)
    progress, bar = _bar(len(tasks), show, desc)
    try:
        return C.run_tasks(tasks, _workers(getattr(args, "workers", None)), progress)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()


# -- compare -----------------------------------------------------------------------------
def cmd_compare(args: argparse.Namespace) -> int:
    scenario = load(args.scenario)
    planners = _planners(args.planners)
    rows = _run(C.compare_tasks(scenario, planners, keep_trajectory=bool(args.out)), args,
                "compare")
    if args.out:
        out = Path(args.out)
        csv_path, json_path = C.write_rows(rows, out, "compare")
        from planner.studies.compare_plot import overlay_figure

        overlay_figure(scenario, rows, out / "paths.png")
    if args.json:
        print(json.dumps([{k: v for k, v in r.items() if k != "trajectory"} for r in rows]))
    else:
        print(f"{scenario.name}: {len(rows)} planners")
        C.print_table(rows, ["planner"], sys.stdout)
        if args.out:
            print(f"wrote {csv_path}, {json_path.name}, paths.png")
    return 0


# -- sweep -------------------------------------------------------------------------------
def _grid(specs: list[str] | None) -> dict[str, list[Any]]:
    grid: dict[str, list[Any]] = {}
    for spec in specs or []:
        try:
            name, values = C.parse_values(spec)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if name in grid:
            raise UsageError(f"--param {name}: given twice")
        grid[name] = values
    return grid


def cmd_sweep(args: argparse.Namespace) -> int:
    grid = _grid(args.param)
    if args.seeds is not None:
        return _seed_sweep(args, grid)
    if args.scenario is None:
        raise UsageError("SCENARIO: give a scenario, or --seeds with --generator")
    if not grid:
        raise UsageError("--param: give at least one NAME=V1,V2,... to sweep")
    scenario = load(args.scenario)
    planner = args.planner or scenario.planner.name
    _planners(planner)
    tasks = _tasks([scenario], [planner], grid)
    rows = _run(tasks, args, "sweep")
    names = list(grid)
    if args.out:
        out = Path(args.out)
        C.write_rows(rows, out, "sweep")
        from planner.studies.compare_plot import sweep_figure

        sweep_figure(rows, names, out / "sweep.png", f"{scenario.name}: {planner}")
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{scenario.name}: {planner}, {len(rows)} runs")
        C.print_table(rows, names, sys.stdout)
        if args.out:
            print(f"wrote {Path(args.out) / 'sweep.csv'}, sweep.json, sweep.png")
    return 0


def _seed_sweep(args: argparse.Namespace, grid: dict[str, list[Any]]) -> int:
    from planner.worlds.generate import GenerateError, generate

    if args.generator is None:
        raise UsageError("--seeds: needs --generator KIND (islands, channels or maze)")
    if args.scenario is not None:
        raise UsageError("SCENARIO: not allowed with --seeds (the generator makes the worlds)")
    try:
        seeds = C.parse_seeds(args.seeds)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    planners = _planners(args.planners or "mpc-fmcbf,mpc-apfcbf,mpc-dc")
    n = len(seeds) * len(planners) * math.prod(len(v) for v in grid.values())
    if n > bounds.MAX_RUNS:  # before generating any world
        raise UsageError(f"--seeds: {n} runs exceed the cap of {bounds.MAX_RUNS}")
    worlds = []
    for seed in seeds:
        try:
            worlds.append(generate(args.generator, seed, gap=args.gap, size=args.size,
                                   resolution=args.resolution))
        except GenerateError as exc:
            raise UsageError(str(exc)) from None
    tasks = _tasks(worlds, planners, grid)
    rows = _run(tasks, args, f"sweep {args.generator}")
    by = "group"
    for r in rows:
        r[by] = r["planner"] + "".join(f" {k}={r[k]}" for k in grid)
    summary = C.summarise_rows(rows, by)
    if args.out:
        out = Path(args.out)
        C.write_rows(rows, out, "runs")
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{args.generator}: seeds {seeds[0]}..{seeds[-1]} ({len(seeds)} worlds), "
          f"{len(rows)} runs; mean [95 % interval]")
    print(C.summary_markdown(summary, by))
    return 0


# -- generate / import-map ---------------------------------------------------------------
def _write_scenario(sc, out: str | None) -> None:
    from planner.contract.scenario import dumps_scenario, save_scenario

    if out:
        save_scenario(sc, out)
        print(f"wrote {out}: '{sc.name}', {len(sc.obstacles)} obstacles, "
              f"{sc.map.width:g} x {sc.map.height:g} m")
    else:
        sys.stdout.write(dumps_scenario(sc))


def cmd_generate(args: argparse.Namespace) -> int:
    from planner.worlds.generate import GenerateError, generate

    try:
        sc = generate(args.kind, args.seed, gap=args.gap, size=args.size,
                      resolution=args.resolution, sensing=args.sensing, rooms=args.rooms)
    except GenerateError as exc:
        raise UsageError(str(exc)) from None
    _write_scenario(sc, args.out)
    return 0


def _xy(spec: str | None, flag: str) -> tuple[float, float] | None:
    if spec is None:
        return None
    try:
        x, y = (float(v) for v in spec.split(","))
        return x, y
    except ValueError:
        raise UsageError(f"{flag} {spec!r}: expected X,Y in metres") from None


def cmd_import_map(args: argparse.Namespace) -> int:
    from planner.contract.scenario import ScenarioError
    from planner.worlds.movingai import MapFormatError, import_map

    if not args.cell > 0:
        raise UsageError(f"--cell: must be > 0, got {args.cell}")
    try:
        sc = import_map(args.file, args.cell, start=_xy(args.start, "--start"),
                        goal=_xy(args.goal, "--goal"), resolution=args.resolution,
                        sensing=args.sensing)
    except MapFormatError as exc:
        raise UsageError(f"{args.file}: {exc}") from None
    except ScenarioError as exc:
        raise UsageError("\n".join(exc.errors)) from None
    _write_scenario(sc, args.out)
    return 0


# -- reproduce ---------------------------------------------------------------------------
def cmd_reproduce(args: argparse.Namespace) -> int:
    from planner.studies.reproduce import reproduce, rerender

    if args.rerender is not None:
        src = Path(args.rerender)
        if not src.is_file():
            raise UsageError(f"--rerender: {src} is not a file")
        try:
            path = rerender(Path(args.out), src, _workers(args.workers))
        except (ValueError, KeyError, json.JSONDecodeError) as exc:
            raise UsageError(f"--rerender {src}: {exc}") from None
        print(f"wrote {path}")
        return 0
    try:
        seeds = C.parse_seeds(args.seeds)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    path = reproduce(Path(args.out), _workers(args.workers), seeds,
                     show_progress=sys.stderr.isatty() and not args.no_progress,
                     quick=args.quick)
    print(f"wrote {path}")
    return 0


def add_commands(sub) -> None:
    """Add the comparison commands to `auv-sandbox`'s subparsers."""
    kinds = bounds.GENERATOR_KINDS  # named there: importing the generators takes 0.3 s

    def common(p, workers: bool = True) -> None:
        if workers:
            p.add_argument("--workers", type=int, help=f"worker processes (default: "
                           f"{bounds.default_workers()}, at most {bounds.MAX_WORKERS})")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser("compare", help="run several planners on one scenario, one row each")
    p.add_argument("scenario", help="a scenario file or a bundled name")
    p.add_argument("--planners", metavar="A,B,...",
                   help=f"default: {','.join(bounds.COMPARISON_PLANNERS)}")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--out", metavar="DIR", help="write compare.csv, compare.json, paths.png")
    common(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("sweep", help="a parameter sweep, or seeded generated worlds")
    p.add_argument("scenario", nargs="?", help="a scenario file or a bundled name")
    p.add_argument("--param", action="append", metavar="NAME=V1,V2,...",
                   help="values of one parameter (repeatable: the cartesian product)")
    p.add_argument("--planner", help="planner of a scenario sweep (default: the scenario's)")
    p.add_argument("--seeds", metavar="A..B", help="generated worlds, e.g. 0..49")
    p.add_argument("--generator", choices=kinds, help="the world generator for --seeds")
    p.add_argument("--planners", metavar="A,B,...",
                   help="planners of a --seeds sweep (default: mpc-fmcbf,mpc-apfcbf,mpc-dc)")
    p.add_argument("--gap", type=float, help="channels: gap width, m (default 3)")
    p.add_argument("--size", type=float, help="generated map side, m (default 60)")
    p.add_argument("--resolution", type=float, help="generated grid, m (default 0.5)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", metavar="DIR", help="write the rows (CSV, JSON) and a plot")
    common(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("generate", help="write a seeded random scenario")
    p.add_argument("kind", metavar="KIND", help=f"one of {', '.join(kinds)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="FILE", help="write here (default: print)")
    p.add_argument("--gap", type=float, help="channels: gap width, m (default 3)")
    p.add_argument("--rooms", type=int, help="maze: rooms per side (default 7)")
    p.add_argument("--size", type=float, help="map side, m (default 60)")
    p.add_argument("--resolution", type=float, help="field grid, m (default 0.5)")
    p.add_argument("--sensing", choices=("global", "local"),
                   help="default: global (crossing: local)")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("import-map", help="a MovingAI .map grid map as a scenario")
    p.add_argument("file", metavar="FILE.map")
    p.add_argument("--cell", type=float, required=True, help="metres per map character")
    p.add_argument("--start", metavar="X,Y", help="start in metres (default: lower left)")
    p.add_argument("--goal", metavar="X,Y", help="goal in metres (default: upper right)")
    p.add_argument("--resolution", type=float, help="field grid, m (default: --cell / 2)")
    p.add_argument("--sensing", choices=("global", "local"), default="global")
    p.add_argument("--out", metavar="FILE", help="write here (default: print)")
    p.set_defaults(func=cmd_import_map)

    p = sub.add_parser("reproduce", help="regenerate the paper's comparisons and report.md")
    p.add_argument("--out", default="docs/reproduction", metavar="DIR")
    p.add_argument("--seeds", default="0..49", metavar="A..B",
                   help="generated worlds per kind for the statistics (default 0..49)")
    p.add_argument("--quick", action="store_true",
                   help="the first 5 of those worlds per kind, 5 jittered starts per "
                        "scenario, 2 noise worlds per kind (the same matrix, smaller)")
    p.add_argument("--rerender", metavar="RESULTS.json",
                   help="write report.md (and the figures) again from a study's results.json "
                        "without re-running it (only the runs a figure draws are re-run)")
    common(p)
    p.set_defaults(func=cmd_reproduce)
