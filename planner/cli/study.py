"""`auv-sandbox study robustness`: the study beyond the paper (currents, noise, tracking,
model error on generated crossing worlds; planner/studies/robustness.py, docs/beyond.md,
docs/robustness/). The study is imported when the command runs, not at startup."""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.cli.common import UsageError


def cmd_depth(args: argparse.Namespace) -> int:
    """`study depth`: over or around (planner/studies/depth.py, docs/depth.md)."""
    from planner.sim.run import default_workers
    from planner.studies.depth import report, run_study

    n = 5 if args.quick else args.worlds
    if not 1 <= n <= 200:
        raise UsageError(f"--worlds: must be in [1, 200], got {n}")
    out = Path(args.out if args.out != "robustness-out" else "depth-out")
    summary = run_study(n, out, args.workers or default_workers(), progress=not args.no_progress)
    print(report(summary), end="")
    print(f"wrote {out / 'report.md'}, summary.json, results.json, over_or_around.png, "
          "gains.png, example_over.png, example_around.png")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from planner.sim.run import default_workers

    if args.name == "depth":
        return cmd_depth(args)
    from planner.studies.robustness import markdown, run_study, settings

    n = 5 if args.quick else args.worlds
    if not 1 <= n <= 200:
        raise UsageError(f"--worlds: must be in [1, 200], got {n}")
    if args.budget_min is not None and not 0 < args.budget_min <= 24 * 60:
        raise UsageError(f"--budget-min: must be in (0, 1440], got {args.budget_min}")
    budget = None if args.budget_min is None else 60.0 * args.budget_min
    factors = None
    if args.factors:
        factors = frozenset(f.strip() for f in args.factors.split(","))
        known = {s.factor for s in settings()}
        if not factors <= known:
            raise UsageError(f"--factors: unknown {sorted(factors - known)}; "
                             f"one of {sorted(known)}")
    summary, whole = run_study(n, Path(args.out), args.workers or default_workers(),
                               not args.no_progress, budget, args.resume, factors)
    print(markdown(summary, whole), end="")
    if whole < n:
        print(f"stopped by --budget-min after {whole} of {n} worlds")
    print(f"wrote {Path(args.out) / 'summary.md'}, summary.json, results.json, robustness.png")
    return 0


def add_command(sub) -> None:
    p = sub.add_parser("study", help="studies beyond the paper (robustness; depth: over "
                       "or around, docs/depth.md)")
    p.add_argument("name", choices=["robustness", "depth"], help="the study to run")
    p.add_argument("--worlds", type=int, default=50, help="generated worlds per setting "
                   "(depth: per kind)")
    p.add_argument("--quick", action="store_true", help="5 worlds per setting")
    p.add_argument("--out", default="robustness-out", metavar="DIR")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--budget-min", type=float, default=None, metavar="MIN",
                   help="start no run after MIN minutes; the outputs hold the whole worlds")
    p.add_argument("--factors", default=None, metavar="F,G",
                   help="only these factors' settings (baseline, current, noise, tracking, "
                        "model error, combined)")
    p.add_argument("--resume", action="store_true",
                   help="keep the whole worlds of DIR/results.json and run the rest")
    p.set_defaults(func=cmd_study)
