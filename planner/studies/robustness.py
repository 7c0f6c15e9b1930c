"""`auv-sandbox study robustness`: what the paper left out, measured.

On generated worlds with crossing movers (`generate("crossing", seed)`), one factor at a
time is moved away from the paper's setting (still water, a perfect sonar, movers'
velocities given, the nominal plant), and all of them at once:

    current     0.2 / 0.4 / 0.6 m/s across the start-goal line, current_aware true and false
    noise       moderate (range 0.2 m, bearing 0.01 rad, 5 % misses, 0.1 % false echoes)
                and high (0.5 m, 0.03 rad, 15 %, 0.5 %); movers' trajectories given, so
                the noise acts on the static map (the evidence map) only
    tracking    movers' velocities estimated (sensing.track_movers), k_sigma = 2, from
                exact detections and from the moderate and high noisy ones
    model error plant inertia x damping 0.7 x 1.3 and 1.3 x 0.7 (simulation.model_error)
    combined    0.4 m/s current, moderate noise, tracking and 1.3 x 0.7, aware true / false

for MPC-FMCBF and MPC-APFCBF on the same worlds (`--worlds`, 50 in the full study, 5
with `--quick`). Reported per setting and planner: success and collision rates with
Wilson 95 % intervals, and minimum clearance (0 for a collision) with a Student-t 95 %
interval of its mean. Writes results.json (every row), summary.json, summary.md and
robustness.png.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.sensing.sonar import NOISE_HIGH, NOISE_MODERATE

PLANNERS = ("mpc-fmcbf", "mpc-apfcbf")
MODERATE, HIGH = NOISE_MODERATE, NOISE_HIGH  # the sonar's named noise levels
WALL_LIMIT_S = 300.0


@dataclass(frozen=True)
class Setting:
    """One departure from the paper's world: a factor, its level and what it changes."""

    name: str
    factor: str
    level: str
    current: float = 0.0  # m/s across the route
    noise: dict[str, float] | None = None
    track: bool = False
    model_error: tuple[float, float] = (1.0, 1.0)  # (mass, damping)
    params: dict[str, Any] = field(default_factory=dict)


def settings() -> list[Setting]:
    out = [Setting("paper", "baseline", "paper")]
    for c in (0.2, 0.4, 0.6):
        for aware in (True, False):
            out.append(Setting(f"current {c}{'' if aware else ' naive'}", "current", str(c),
                               current=c, params={"current_aware": aware}))
    out += [Setting("noise moderate", "noise", "moderate", noise=MODERATE),
            Setting("noise high", "noise", "high", noise=HIGH),
            Setting("tracking", "tracking", "exact", track=True),
            Setting("tracking noise moderate", "tracking", "moderate", noise=MODERATE,
                    track=True),
            Setting("tracking noise high", "tracking", "high", noise=HIGH, track=True),
            Setting("model 0.7 x 1.3", "model error", "0.7/1.3", model_error=(0.7, 1.3)),
            Setting("model 1.3 x 0.7", "model error", "1.3/0.7", model_error=(1.3, 0.7))]
    for aware in (True, False):
        out.append(Setting(f"combined{'' if aware else ' naive'}", "combined", "all",
                           current=0.4, noise=MODERATE, track=True, model_error=(1.3, 0.7),
                           params={"current_aware": aware}))
    return out


def world(seed: int, s: Setting) -> dict[str, Any]:
    """The generated crossing world `seed` under setting `s`, as a scenario dict."""
    from planner.worlds.generate import generate

    data = generate("crossing", seed).model_dump(mode="json")
    sx, sy = data["start"]["x"], data["start"]["y"]
    gx, gy = data["goal"]["x"], data["goal"]["y"]
    d = math.hypot(gx - sx, gy - sy)
    across = ((gy - sy) / d, -(gx - sx) / d)  # the route turned 90 degrees clockwise
    if s.current > 0:
        v = [round(s.current * across[0], 6), round(s.current * across[1], 6)]
        data["environment"] = {"current": {"kind": "uniform", "velocity": v}}
    if s.noise is not None:
        data["sensing"]["noise"] = dict(s.noise)
    data["sensing"]["track_movers"] = s.track
    if s.model_error != (1.0, 1.0):
        data["simulation"]["model_error"] = {"mass": s.model_error[0],
                                             "damping": s.model_error[1]}
    return data


def chosen(factors: frozenset[str] | None = None) -> list[Setting]:
    """The settings of these factors (all without), in the study's order."""
    return [s for s in settings() if factors is None or s.factor in factors]


def tasks(n_worlds: int, first: int = 0, factors: frozenset[str] | None = None) -> list:
    """The runs of worlds first .. n_worlds - 1, world by world (every setting and
    planner of world k before world k + 1), so a study cut short has whole worlds."""
    from planner.contract.scenario import dumps_scenario, parse_scenario
    from planner.sim.run import RunTask

    out = []
    for seed in range(first, n_worlds):
        for s in chosen(factors):
            text = dumps_scenario(parse_scenario(world(seed, s)))
            for planner in PLANNERS:
                labels = {"setting": s.name, "factor": s.factor, "level": s.level,
                          "current_aware": s.params.get("current_aware", True),
                          "world": seed}
                out.append(RunTask(text, planner, dict(s.params), labels, False,
                                   WALL_LIMIT_S))
    return out


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (setting, planner): n, success, collisions (Wilson) and clearance (mean CI);
    against the paper's setting on the same worlds: the paired clearance difference
    (mean CI) and how many worlds' paths differ (so a setting that changes nothing shows
    as 0 of n); the median number of field updates and of the tracked velocity error."""
    from planner.studies.compare import mean_ci, wilson

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["setting"], r["planner"]), []).append(r)
    paper = {(r["planner"], r["world"]): r for r in rows if r["setting"] == "paper"}
    order = [s.name for s in settings()]
    out = []
    for (name, planner), rs in sorted(groups.items(),
                                      key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        n = len(rs)
        ok = sum(1 for r in rs if r["reached"] and not r["collided"])
        hit = sum(1 for r in rs if r["collided"])
        errs = [r["mover_velocity_error"]["median"] for r in rs if r.get("mover_velocity_error")]
        pairs = [(r, paper[planner, r["world"]]) for r in rs
                 if (planner, r.get("world")) in paper]
        out.append({
            "setting": name, "factor": rs[0]["factor"], "level": rs[0]["level"],
            "current_aware": rs[0]["current_aware"], "planner": planner, "n": n,
            "success": wilson(ok, n), "collisions": wilson(hit, n),
            "clearance": mean_ci([_clearance(r) for r in rs]),
            "clearance_vs_paper": (mean_ci([_clearance(a) - _clearance(b) for a, b in pairs])
                                   if name != "paper" else None),
            "paths_changed": sum(1 for a, b in pairs
                                 if abs(a["path_length"] - b["path_length"]) > 1e-3),
            "timeouts": sum(1 for r in rs if r["status"] in ("timeout", "wall-timeout")),
            "field_updates_median": float(statistics.median([r["field_updates"] for r in rs])),
            "velocity_error_median": float(statistics.median(errs)) if errs else None,
        })
    return out


def _clearance(r: dict[str, Any]) -> float:
    return 0.0 if r["collided"] else (r["min_clearance"] or 0.0)


def _ci(v, pct: bool = False) -> str:
    if v is None or (isinstance(v[0], float) and math.isnan(v[0])):
        return "-"
    if pct:
        return f"{100 * v[0]:.0f} % [{100 * v[1]:.0f}, {100 * v[2]:.0f}]"
    return f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]"


def markdown(summary: list[dict[str, Any]], n_worlds: int) -> str:
    counts = sorted({s["n"] for s in summary}) or [n_worlds]
    worlds = str(counts[0]) if len(counts) == 1 else f"{counts[0]} to {counts[-1]} (column n)"
    lines = [f"Robustness study, {worlds} generated crossing worlds per setting "
             "(95 % intervals: Wilson for rates, Student-t for the mean clearance and for "
             "the mean paired difference from the paper's setting on the same worlds; a "
             "collision counts as clearance 0). Changed paths: worlds whose path differs "
             "from the paper setting's by more than 1 mm.", "",
             "| setting | planner | n | success | collisions | clearance m | vs paper m | "
             "timeouts | changed paths | field updates | velocity error m/s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in summary:
        ve = "-" if s["velocity_error_median"] is None else f"{s['velocity_error_median']:.2g}"
        changed = "-" if s["setting"] == "paper" else f"{s['paths_changed']} of {s['n']}"
        lines.append(f"| {s['setting']} | {s['planner']} | {s['n']} | "
                     f"{_ci(s['success'], True)} | "
                     f"{_ci(s['collisions'], True)} | {_ci(s['clearance'])} | "
                     f"{_ci(s.get('clearance_vs_paper'))} | {s['timeouts']} | {changed} | "
                     f"{s['field_updates_median']:.0f} | {ve} |")
    return "\n".join(lines) + "\n"


def figure(summary: list[dict[str, Any]], path: Path) -> None:
    """Success rate and mean clearance per setting, one marker per planner, intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s.name for s in settings()]
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for k, planner in enumerate(PLANNERS):
        rows = {s["setting"]: s for s in summary if s["planner"] == planner}
        xs = [i + (k - 0.5) * 0.25 for i, n in enumerate(names) if n in rows]
        for ax, key, scale in ((axes[0], "success", 100.0), (axes[1], "clearance", 1.0)):
            vals = [rows[n][key] for n in names if n in rows]
            mid = [scale * (v[0] if v else math.nan) for v in vals]
            # max(0, ...): Wilson's and the t interval's ends round to a hair inside p
            lo = [max(0.0, scale * (v[0] - v[1])) if v else 0.0 for v in vals]
            hi = [max(0.0, scale * (v[2] - v[0])) if v else 0.0 for v in vals]
            ax.errorbar(xs, mid, yerr=[lo, hi], fmt="o" if k == 0 else "s", capsize=3,
                        label=planner)
    axes[0].set_ylabel("success, %")
    axes[0].set_ylim(-5, 105)
    axes[1].set_ylabel("min clearance, m (0 = collision)")
    axes[1].set_xticks(range(len(names)), names, rotation=35, ha="right")
    axes[0].legend(loc="lower left")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("Beyond the paper: currents, sonar noise, tracked movers, model error")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _complete_worlds(rows: list[dict[str, Any]], factors: frozenset[str] | None = None) -> int:
    """How many worlds 0, 1, ... have every one of their runs in `rows`."""
    per = len(chosen(factors)) * len(PLANNERS)
    count: dict[int, int] = {}
    for r in rows:
        count[r["world"]] = count.get(r["world"], 0) + 1
    k = 0
    while count.get(k, 0) >= per:
        k += 1
    return k


def whole_worlds(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Per setting: how many worlds 0, 1, ... have both planners' runs."""
    have: dict[str, set] = {}
    for r in rows:
        have.setdefault(r["setting"], set()).add((r["world"], r["planner"]))
    out = {}
    for name, runs in have.items():
        k = 0
        while all((k, p) in runs for p in PLANNERS):
            k += 1
        out[name] = k
    return out


def write_outputs(rows: list[dict[str, Any]], out: Path,
                  factors: frozenset[str] | None = None) -> tuple[list, int]:
    """results.json, summary.json, summary.md and robustness.png from the rows of the
    whole worlds among `rows` (per setting: rows merged from two runs may hold more
    worlds of some settings); returns the summary and the fewest worlds of a setting."""
    whole = whole_worlds(rows)
    rows = sorted((r for r in rows if r["world"] < whole[r["setting"]]),
                  key=lambda r: (r["world"], r["setting"], r["planner"]))
    n = min([v for v in whole.values() if v] or [0])
    summary = summarise(rows)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
    (out / "summary.json").write_text(json.dumps({"worlds": n, "settings": summary},
                                                 indent=1) + "\n")
    (out / "summary.md").write_text(markdown(summary, n))
    if summary:
        figure(summary, out / "robustness.png")
    return summary, n


def run_study(n_worlds: int, out: Path, workers: int, progress: bool = True,
              budget_s: float | None = None, resume: bool = False,
              factors: frozenset[str] | None = None) -> tuple[list, int]:
    """Run the study world by world, rewriting the outputs after each whole world (so a
    study stopped at any point leaves whole worlds, labelled with their number). With
    `budget_s`, no run starts after that many seconds; with `resume`, the worlds already
    whole in out/results.json are kept and not run again."""
    import concurrent.futures as cf
    import time

    from planner.sim.run import WorkerPool, deterministic, run_to_end

    rows: list[dict[str, Any]] = []
    if resume and (out / "results.json").exists():
        rows = json.loads((out / "results.json").read_text())
        rows = [r for r in rows if r["world"] < _complete_worlds(rows, factors)]
    first = _complete_worlds(rows, factors)
    todo = tasks(n_worlds, first, factors)
    t0 = time.monotonic()
    whole = first

    def over() -> bool:
        return budget_s is not None and time.monotonic() - t0 > budget_s

    def done(row: dict[str, Any], k: int) -> None:
        nonlocal whole
        rows.append(deterministic(row))
        if progress:
            print(f"\r{k}/{len(todo)} runs, {time.monotonic() - t0:.0f} s", end="",
                  file=sys.stderr, flush=True)
        if _complete_worlds(rows, factors) > whole:
            whole = _complete_worlds(rows, factors)
            write_outputs(rows, out, factors)

    if workers <= 1:
        for k, t in enumerate(todo, 1):
            if over():
                break
            done(run_to_end(t), k)
    else:
        with WorkerPool(workers) as pool:
            it, live, k = iter(todo), set(), 0
            while True:
                while len(live) < 2 * workers and not over():
                    t = next(it, None)
                    if t is None:
                        break
                    live.add(pool.submit(run_to_end, t))
                if not live:
                    break
                finished, live = cf.wait(live, return_when=cf.FIRST_COMPLETED)
                for f in finished:
                    k += 1
                    done(f.result(), k)
    if progress:
        print(file=sys.stderr)
    return write_outputs(rows, out, factors)
