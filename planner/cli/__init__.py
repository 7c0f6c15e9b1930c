"""The `auv-sandbox` command (also `python -m planner`).

Bad input (an unknown scenario, an invalid file, an unknown parameter) exits 2 with a
message that names the problem; a run that ends without reaching the goal exits 0 and
says so in its metrics.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from planner.cli.common import EXIT_BAD_INPUT, UsageError, load
from planner.contract.jsonvalue import json_or_text, split_assignment

# The library (numpy, scipy, shapely, pydantic, the planners) is imported inside the
# commands that use it, so `--help` and argument errors answer at once.
from planner.sim.bounds import WALL_LIMIT_S

__all__ = ["EXIT_BAD_INPUT", "UsageError", "build_parser", "main", "parse_param_args"]

_load = load  # its old name here, for commands written against it


def parse_param_args(items: list[str] | None) -> dict[str, Any]:
    """KEY=VALUE strings to a dict; VALUE is read as JSON when it parses, else a string."""
    out: dict[str, Any] = {}
    for item in items or []:
        try:
            key, value = split_assignment(item, "KEY=VALUE")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        out[key] = json_or_text(value)
    return out


def _progress(sim, enabled: bool):
    if not enabled:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=round(sim.scenario.simulation.max_time, 1), unit="s", desc="simulating",
               file=sys.stderr, bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s sim [{elapsed}]")

    def update(sim, rec) -> None:
        bar.n = round(min(sim.t, bar.total), 1)
        bar.set_postfix_str(f"d_goal={sim.distance_to_goal():.1f} m", refresh=False)
        bar.refresh()

    return update, bar


def _print_metrics(metrics: dict[str, Any], out=sys.stdout) -> None:
    width = max(len(k) for k in metrics)
    for k, v in metrics.items():
        if isinstance(v, dict):
            v = ", ".join(f"{a}={b}" for a, b in v.items()) or "-"
        print(f"{k:<{width}}  {v}", file=out)


def cmd_run(args: argparse.Namespace) -> int:
    from planner.contract.scenario import dumps_scenario
    from planner.planners.base import ParamError
    from planner.sim.run import RunTask, finish, open_run

    scenario = load(args.scenario)
    task = RunTask(dumps_scenario(scenario), args.planner, parse_param_args(args.param),
                   keep_trajectory=True, wall_limit_s=args.wall_limit)
    try:
        sim = open_run(task)
    except ParamError as exc:
        raise UsageError(str(exc)) from None
    show = sys.stderr.isatty() and not args.no_progress
    progress, bar = _progress(sim, show)
    try:
        row = finish(sim, task, progress)
    finally:
        if bar is not None:
            bar.close()
    trajectory = row.pop("trajectory")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "trajectory.json").write_text(json.dumps(trajectory) + "\n")
        (out / "metrics.json").write_text(json.dumps(row, indent=2) + "\n")
        from planner.studies.plot import run_figure

        run_figure(sim, out / "run.png")
    if args.json:
        print(json.dumps(row))
    else:
        print(f"{scenario.name}: {row['status']}")
        _print_metrics(row)
        if args.out:
            print(f"wrote {Path(args.out) / 'trajectory.json'}, metrics.json, run.png")
    return 0


def _wall_limit(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return v


def cmd_validate(args: argparse.Namespace) -> int:
    scenario = load(args.file)  # the model checks the planner and its parameters
    print(f"{args.file}: valid scenario '{scenario.name}' "
          f"({len(scenario.obstacles)} obstacles, {scenario.sensing.mode} sensing, "
          f"planner {scenario.planner.name})")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from planner.contract.scenario import bundled_names, load_scenario

    rows = []
    for name in bundled_names():
        sc = load_scenario(name)
        rows.append({"name": name, "description": sc.description,
                     "sensing": sc.sensing.mode, "obstacles": len(sc.obstacles)})
    if args.json:
        print(json.dumps(rows))
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['sensing']:<6}  {r['description']}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from planner.contract.scenario import json_schema

    print(json.dumps(json_schema(), indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="auv-sandbox",
        description="AUV motion-planning sandbox: MPC-FMCBF and the planners it is compared with.",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run one scenario and print its metrics")
    p.add_argument("scenario", help="a scenario file or a bundled name (see `scenarios`)")
    p.add_argument("--planner", help="planner name (default: the scenario's), e.g. "
                                      "mpc-fmcbf, mpc-apfcbf, mpc-dc, astar, fmm; an unknown "
                                      "name is refused with the list of available ones")
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="override a planner parameter (repeatable), e.g. gamma=0.15")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--out", metavar="DIR", help="write trajectory.json, metrics.json, run.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--wall-limit", type=_wall_limit, default=WALL_LIMIT_S, metavar="S",
                   help=f"stop the run (status wall-timeout) after S seconds of wall clock "
                        f"(default {WALL_LIMIT_S:g})")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="check a scenario file against the contract")
    p.add_argument("file")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("schema", help="print the scenario JSON Schema")
    p.set_defaults(func=cmd_schema)

    # The comparison commands (compare, sweep, generate, import-map, reproduce).
    from planner.cli.comparison import add_commands

    add_commands(sub)
    from planner.cli.coast import add_commands as add_coast_commands

    add_coast_commands(sub)  # import-coast

    # `study robustness` (planner/studies/robustness.py): beyond the paper.
    from planner.cli.study import add_command as add_study

    add_study(sub)

    # Further commands plug in through entry points (group "auv_sandbox.commands"): each
    # is a callable taking this subparsers object. The web server registers `api` and
    # `serve` this way, so the planner library never imports it.
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group="auv_sandbox.commands"), key=lambda e: e.name):
        ep.load()(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"auv-sandbox {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
