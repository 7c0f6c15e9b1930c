"""`auv-sandbox reproduce`: the paper's comparisons on the bundled scenarios beside its
published figures, and a sensitivity study: every ordering re-measured with the
baselines' open parameters and the MPC's numerical choices swept, on the bundled
scenarios and over generated worlds (docs/comparison.md, "reproduce").

Nothing here is tuned: every planner runs with its documented defaults except for the
one parameter a sweep changes. Every figure and sentence of the report comes from the
runs it describes (planner.studies.report); the runs are `planner.studies.compare.Task`s on
the process pool.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.contract.scenario import load_scenario
from planner.studies import compare as C
from planner.studies import report as R
from planner.studies import sensitivity as S
from planner.studies.investigate import Investigation

PAPER = {  # method page, section 6 (Tian & Chen 2025, section 6)
    "coastal": {"astar": (191.1, 0.0), "fmm": (191.1, 0.0), "mpc-apfcbf": (190.4, 0.97),
                "mpc-fmcbf": (195.2, 1.86)},
    "narrow-waterway": {"mpc-fmcbf": 0.48, "mpc-apfcbf": 0.20, "mpc-dc": 0.20},
    "gamma": {0.035: 0.48, 0.15: 0.29, 0.35: 0.20},
    "moving-obstacles": {"mpc-fmcbf": (100.22, 1.76), "mpc-apfcbf": (95.96, 0.13)},
}
DPI = 80
KINDS = ("islands", "channels", "maze")
ORDERINGS = (  # the paper's orderings on its scenarios, with its figures
    R.Ordering("coastal", "mpc-fmcbf", "mpc-apfcbf", "1.86 > 0.97"),
    R.Ordering("coastal", "mpc-fmcbf", "astar", "1.86 > 0"),
    R.Ordering("coastal", "mpc-fmcbf", "fmm", "1.86 > 0"),
    R.Ordering("narrow-waterway", "mpc-fmcbf", "mpc-apfcbf", "0.48 > 0.20"),
    R.Ordering("narrow-waterway", "mpc-fmcbf", "mpc-dc", "0.48 > 0.20"),
    R.Ordering("moving-obstacles", "mpc-fmcbf", "mpc-apfcbf", "1.76 > 0.13"),
)
SCENARIO_PLANNERS = {"coastal": C.COMPARISON_PLANNERS, "narrow-waterway": S.MPCS,
                     "moving-obstacles": ("mpc-fmcbf", "mpc-apfcbf")}


@dataclass
class Plan:
    """What to run. The defaults are the full study; tests shrink every part."""

    seeds: Sequence[int] = tuple(range(50))
    kinds: Sequence[str] = KINDS
    sweeps: Sequence[S.Sweep] = field(default_factory=S.default_sweeps)
    gen_options: dict[str, Any] = field(default_factory=dict)
    crossing: bool = True
    bundled: bool = True  # the paper's scenarios, the investigation and robustness
    figures: bool = True


def _by(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["planner"]: r for r in rows}


def _metric_table(rows: list[dict[str, Any]], paper: dict[str, Any], kind: str) -> list[str]:
    f = R.f
    cols = {"length": ("length (m)", "paper length (m)", "min clearance (m)",
                       "paper clearance (m)", "time (s)"),
            "time": ("travel time (s)", "paper time (s)", "min clearance (m)",
                     "paper clearance (m)", "length (m)"),
            "clearance": ("min clearance (m)", "paper clearance (m)", "length (m)",
                          "time (s)")}[kind]
    head = "| planner | status | " + " | ".join(cols) + " | fallback steps | step ms (median) |"
    out = [head, "|" + " --- |" * (head.count("|") - 1)]
    for r in rows:
        p = paper.get(r["planner"])
        tail = f"{r['infeasible_steps']} | {f(r['step_time_ms']['median'], 2)} |"
        if kind == "length":
            pl, pc = p if p else (None, None)
            vals = (f(r["path_length"], 1), f(pl, 1), f(r["min_clearance"]), f(pc),
                    f(r["travel_time"], 1))
        elif kind == "time":
            pt, pc = p if p else (None, None)
            vals = (f(r["travel_time"]), f(pt), f(r["min_clearance"]), f(pc),
                    f(r["path_length"], 1))
        else:
            vals = (f(r["min_clearance"]), f(p), f(r["path_length"], 1),
                    f(r["travel_time"], 1))
        out.append(f"| {r['planner']} | {r['status']} | " + " | ".join(vals) + f" | {tail}")
    return out


def _convergence() -> dict[str, Any]:
    from planner.sim.simulation import Simulation

    sc = load_scenario("convergence")
    sim = Simulation(sc)
    res = sim.run()
    tc = np.array([r.decision.t_c for r in res.records])
    straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y) - sc.goal.tolerance
    return {"metrics": res.metrics.to_dict(), "straight": straight,
            "tc_increases": int((np.diff(tc) >= 0).sum()), "steps": len(tc), "sim": sim}


def _runner(workers: int, show_progress: bool):
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(desc="reproduce", unit="run", file=sys.stderr)

    def run(tasks: list[C.Task]) -> list[dict[str, Any]]:
        base = bar.n if bar is not None else 0
        if bar is not None:
            bar.total = base + len(tasks)

        def prog(done: int, total: int) -> None:
            if bar is not None:
                bar.n = base + done
                bar.refresh()

        return C.run_tasks(tasks, workers, prog)

    return run, bar


def _cpu() -> float:
    """CPU seconds of this process and of its reaped children (the pool's workers and
    the world generator's), user + system: what load does not inflate."""
    import resource

    me, ch = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def build(plan: Plan, m: S.Matrix, workers: int = 1) -> dict[str, Any]:
    """Every study of the plan, its tasks added to `m` (nothing runs yet)."""
    from planner.worlds.generate import KINDS as GEN_KINDS
    from planner.worlds.generate import generate

    built: dict[str, Any] = {"scenarios": {}, "investigation": None}
    if plan.bundled:
        for name, planners in SCENARIO_PLANNERS.items():
            sweeps = S.sweeps_for(planners, plan.sweeps)
            if name == "moving-obstacles":
                sweeps += S.sweeps_for(planners, [S.MOVING_PREDICTION])
            needed = {x for o in ORDERINGS if o.where == name for x in (o.a, o.b)}
            st = S.ScenarioStudy(name, load_scenario(name), planners, sweeps,
                                 needed=[p for p in planners if p in needed])
            st.build(m)
            built["scenarios"][name] = st
        inv = Investigation(built["scenarios"])
        inv.build(m)
        built["investigation"] = inv
    verdict_sweeps = S.sweeps_for(S.MPCS, plan.sweeps)
    gen = S.GeneratedStudy(plan.kinds, plan.seeds,
                           verdict_sweeps + S.sweeps_for(S.MPCS, [S.GAMMA_MATCH]),
                           gen_options=dict(plan.gen_options))
    gen.build(m, generate, workers)
    built["generated"], built["verdict_sweeps"] = gen, verdict_sweeps
    mp = S.sweeps_for(S.MPCS, [S.MOVING_PREDICTION])
    if plan.crossing and "crossing" in GEN_KINDS and mp:
        cross = S.GeneratedStudy(("crossing",), plan.seeds, mp,
                                 gen_options=dict(plan.gen_options))
        cross.build(m, generate, workers)
        built["crossing"] = cross
    else:
        built["crossing"] = None
        built["crossing_missing"] = [x for x, ok in (
            ("the generator kind `crossing`", "crossing" in GEN_KINDS),
            ("the MPC parameter `moving_prediction`", bool(mp))) if not ok]
    return built


def reproduce(out: Path, workers: int = 2, seeds: list[int] | None = None,
              show_progress: bool = False, quick: bool = False,
              plan: Plan | None = None) -> Path:
    """Run everything and write out/report.md (+ PNGs, results.json)."""
    if plan is None:
        plan = Plan()
        if seeds is not None:
            plan.seeds = tuple(seeds)
        if quick:
            plan.seeds = tuple(plan.seeds[:5])
    out.mkdir(parents=True, exist_ok=True)
    t_start, load0, cpu0 = time.perf_counter(), _load(), _cpu()
    m = S.Matrix()
    built = build(plan, m, workers)
    run, bar = _runner(workers, show_progress)
    try:
        m.run(run)
        conv = _convergence() if plan.bundled else None
    finally:
        if bar is not None:
            bar.close()
    elapsed, load1 = time.perf_counter() - t_start, _load()
    cpu = round(_cpu() - cpu0, 1)
    (out / "results.json").write_text(json.dumps({  # first: the runs survive a report bug
        "seeds": list(plan.seeds), "kinds": list(plan.kinds), "wall_time_s": round(elapsed, 1),
        "cpu_s": cpu, "workers": workers, "loads": [load0, load1], "runs": [
            {"key": list(k), **{a: b for a, b in r.items() if a != "trajectory"}}
            for k, r in m.rows.items()]}, indent=1) + "\n")
    L = _report(plan, m, built, conv, out, elapsed, workers, (load0, load1), cpu)
    (out / "report.md").write_text("\n".join(L) + "\n")
    return out / "report.md"


def rerender(out: Path, results: Path, workers: int = 2,
             loads: tuple[float | None, float | None] | None = None,
             plan: Plan | None = None) -> Path:
    """report.md again from a full study's results.json: the same rows, by key (the text
    changes, not the runs). Only the runs a figure draws are re-run, for their
    trajectories; a re-run whose row differs from the stored one beyond the wall-clock
    keys raises RuntimeError (the simulation is deterministic)."""
    from planner.sim.run import deterministic

    data = json.loads(Path(results).read_text())
    plan = plan or Plan(seeds=tuple(data["seeds"]), kinds=tuple(data["kinds"]))
    m = S.Matrix()
    built = build(plan, m, workers)
    rows = {tuple(r["key"]): {a: b for a, b in r.items() if a != "key"} for r in data["runs"]}
    missing = [k for k in m.tasks if k not in rows]
    if missing:
        raise ValueError(f"{results}: {len(missing)} runs of the study are missing, "
                         f"e.g. {missing[0]}")
    m.rows.update({k: rows[k] for k in m.tasks})
    redo = [k for k, t in m.tasks.items() if t.keep_trajectory]
    for k, r in zip(redo, C.run_tasks([m.tasks[k] for k in redo], workers), strict=True):
        if deterministic({a: b for a, b in r.items() if a != "trajectory"}) != \
                deterministic(m.rows[k]):
            raise RuntimeError(f"re-run of {k} differs from {results}")
        m.rows[k] = {**m.rows[k], "trajectory": r["trajectory"]}
    conv = _convergence() if plan.bundled else None
    out.mkdir(parents=True, exist_ok=True)
    L = _report(plan, m, built, conv, out, data["wall_time_s"], data["workers"],
                tuple(loads or data.get("loads") or ()), data.get("cpu_s"))
    (out / "report.md").write_text("\n".join(L) + "\n")
    return out / "report.md"


def _report(plan: Plan, m: S.Matrix, built: dict[str, Any], conv: dict[str, Any] | None,
            out: Path, elapsed: float, workers: int, loads: tuple, cpu: float | None = None
            ) -> list[str]:
    from planner.studies.compare import summary_markdown

    gen: S.GeneratedStudy = built["generated"]
    res0 = float(plan.gen_options.get("resolution", 0.5))
    load = " and ".join(f"{x:.1f}" for x in loads if x is not None)
    L = ["# Reproduction of the paper's comparison, and how far its orderings depend on our "
         "choices", "",
         f"Generated by `auv-sandbox reproduce` ({time.strftime('%Y-%m-%d')}, "
         f"{elapsed / 60:.1f} min wall time for {len(m.rows)} runs on {workers} worker(s)"
         + (f", 1-min load average {load} at start and end" if load else "")
         + f", Python {platform.python_version()}). " + R.study_cost(m.rows, cpu)
         + " Every planner runs with its documented "
         "defaults except the one parameter a sweep changes. The paper's maps are not "
         "published, so its numbers cannot be matched to the digit; what a reproduction "
         "can test is its *orderings*.", "",
         "Geometric planners (A*, FMM, Q-learning) follow their path kinematically at "
         "u_max = 2 m/s; the MPC planners run the full closed loop (kinematic MPC, PID "
         "tracking, Table 2 dynamics). Clearance is the exact distance from the simulated "
         "trajectory to the true obstacles.", "",
         "**Verdicts.** An ordering \"A clearance > B\" is measured at every value of every "
         "swept parameter that changes A or B. On a bundled scenario (one run each) it "
         f"*holds* when A's clearance exceeds B's by at least {R.V.TIE_M:g} m, *fails* when "
         "it falls short by as much, and is a *tie* in between. Over generated worlds it "
         "is the mean of the paired per-world difference with a Student-t 95 % interval: "
         "*holds* when the interval lies above 0, *fails* below, *tie* otherwise. A run "
         "that collides counts 0 m; one that does not reach the goal counts 0 m against "
         "one that does (both failing: the pair is dropped). *Depends on X* names the "
         "values between which the state changes and, for a numeric X, where the "
         "interpolated difference crosses 0. Rates: Wilson 95 % intervals; means: "
         "Student t.", ""]
    measured: list[R.Measured] = []
    extra: list[tuple[str, str, str]] = []
    sts: dict[str, S.ScenarioStudy] = built["scenarios"]
    inv: Investigation | None = built["investigation"]
    for o in ORDERINGS:
        if o.where in sts:
            st = sts[o.where]
            measured.append(R.measure_scenario(o, st, m, st.sweeps))
    if inv is not None:
        extra += inv.extra_orderings(m)
    gen_measured = [R.measure_generated(R.Ordering(k, "mpc-fmcbf", b), gen, m,
                                        built["verdict_sweeps"], res0)
                    for k in plan.kinds for b in ("mpc-apfcbf", "mpc-dc")]
    cross = built["crossing"]
    if cross is not None:
        gen_measured += [R.measure_generated(R.Ordering("crossing", "mpc-fmcbf", b), cross, m,
                                             cross.sweeps, res0)
                         for b in ("mpc-apfcbf", "mpc-dc")]
    L += ["## The orderings", "", *R.orderings_table(measured, extra), "",
          *R.stopped_early(m.rows, C.WALL_LIMIT_S, S.STALL_S)]
    if gen_measured:
        L += [f"Over generated worlds ({len(plan.seeds)} per kind; not orderings the paper "
              "reports, the same comparison on many maps):", "",
              *R.orderings_table(gen_measured), ""]
    L += ["### Each ordering at each swept value", "",
          *R.sweep_detail(measured + gen_measured), ""]
    if inv is not None:
        L += _scenario_sections(m, sts, conv, out, plan.figures)
        L += inv.sections(m, PAPER)
        if plan.figures and inv.gamma_rows:
            from planner.studies.compare_plot import sweep_figure

            sweep_figure(inv.gamma_rows, ["gamma"], out / "gamma-sweep.png",
                         "narrow waterway: MPC-FMCBF, gamma sweep", DPI)
            L += ["![gamma sweep](gamma-sweep.png)", ""]
    L += _generated_sections(plan, m, gen, built, res0, summary_markdown)
    L += ["## What the study cost", "", "Per planner, every run of the study (wall times on "
          "this machine at its load; the real-time factor is simulated over wall time):", "",
          *R.cost_table(m.rows), ""]
    L += ["## Reproduce", "", "```", "auv-sandbox reproduce --out docs/reproduction   "
          "# the full study", "auv-sandbox reproduce --quick --out /tmp/repro   "
          "# 5 worlds per kind", "```"]
    return L


def _scenario_sections(m: S.Matrix, sts: dict[str, S.ScenarioStudy], conv, out: Path,
                       figures: bool) -> list[str]:
    from planner.studies.compare_plot import overlay_figure

    base = {k: [st.row(m, "base", None, p) for p in st.planners] for k, st in sts.items()}
    if figures:
        for k, title in (("coastal", "coastal (global): all six planners"),
                         ("narrow-waterway", "narrow waterway (local sonar)"),
                         ("moving-obstacles", "moving obstacles (local sonar)")):
            overlay_figure(sts[k].scenario, base[k], out / f"{k}.png", title, DPI)
    c = base["coastal"]
    L = ["## Coastal map (global): all six planners", "",
         *_metric_table(c, PAPER["coastal"], "length"), "",
         "Planner cost: " + "; ".join(f"{r['planner']} {json.dumps(r.get('planner_stats'))}"
                                      for r in c if r.get("planner_stats")
                                      and r["planner"] not in S.MPCS), "",
         "![coastal](coastal.png)", "",
         "## Narrow waterway (local sonar)", "",
         *_metric_table(base["narrow-waterway"], PAPER["narrow-waterway"], "clearance"), "",
         "![narrow waterway](narrow-waterway.png)", "",
         "## Moving obstacles (local sonar)", "",
         *_metric_table(base["moving-obstacles"], PAPER["moving-obstacles"], "time"), "",
         "![moving obstacles](moving-obstacles.png)", ""]
    items = [(f"{k}: {r['planner']}", r) for k, rows in base.items() for r in rows
             if r["planner"] in S.MPCS]
    table = R.d_clip_table(items)
    if table:
        local = [(lab, R.d_clip_of(r)) for lab, r in items
                 if sts[lab.split(":")[0]].scenario.sensing.mode == "local" and R.d_clip_of(r)]
        shrank = [lab for lab, d in local if d["last"] < d["first"]]
        L += ["## The barrier band d_clip the runs used", "",
              "From each run's field rebuilds (`planner_stats.d_clip`). "
              + (f"With local sonar the band alpha_clip max(d) is computed on the known map: "
                 f"it shrank between the first and the last rebuild in {len(shrank)} of the "
                 f"{len(local)} local-sonar runs with a band." if local else ""),
              "", *table, ""]
    if conv is not None:
        cm = conv["metrics"]
        if figures:
            tr = conv["sim"].trajectory
            overlay_figure(load_scenario("convergence"),
                           [{**cm, "trajectory": {"x": tr.x, "y": tr.y, "t": tr.t}}],
                           out / "convergence.png", "convergence (no obstacles): MPC-FMCBF",
                           DPI)
        L += ["## Convergence (no obstacles)", "",
              f"MPC-FMCBF: {cm['status']}, path {cm['path_length']:.2f} m against "
              f"{conv['straight']:.2f} m straight to the goal circle "
              f"({100 * (cm['path_length'] / conv['straight'] - 1):+.2f} %), t_c rose or "
              f"stayed at {conv['tc_increases']} of {conv['steps'] - 1} steps (paper: "
              "near-straight, t_c strictly decreasing).", "", "![convergence](convergence.png)",
              ""]
    return L


def _generated_sections(plan: Plan, m: S.Matrix, gen: S.GeneratedStudy, built, res0: float,
                        summary_markdown) -> list[str]:
    L = [f"## Generated worlds ({len(plan.seeds)} per kind)", "",
         "Worlds from `auv-sandbox generate KIND --seed N` (defaults: 60 m x 60 m, 0.5 m "
         "grid, global sensing; channels with 3 m gaps, a 7 x 7 maze with 4 m corridors). "
         "Clearance is over all runs (0 for a collision); length and time over successful "
         "runs.", ""]
    for kind in plan.kinds:
        rows = [r for p in gen.base_planners for r in gen.rows(m, kind, "base", None, p)]
        L += [f"### {kind}", "", summary_markdown(C.summarise_rows(rows)), "",
              "d_clip used (range over worlds and rebuilds): " + ", ".join(
                  f"{R.SHORT[p]} {R.d_clip_range(gen.rows(m, kind, 'base', None, p))}"
                  for p in ("mpc-fmcbf", "mpc-dc")), ""]
    for sw in built["verdict_sweeps"]:
        L += [f"### Sensitivity: {sw.name}" + (f" ({', '.join(sw.planners)} varied)"
                                               if not sw.scenario_field else ""), "",
              *R.generated_sweep_table(gen, m, sw, res0), ""]
    if any(k[1] == "gamma-match" for k in gen.keys):
        L += ["### The gamma at which MPC-APFCBF matches MPC-FMCBF's clearance", "",
              "MPC-FMCBF at its default gamma against MPC-APFCBF over a gamma grid, mean "
              "clearance over the worlds:", ""]
        for kind in plan.kinds:
            target = R.mean_clearance(gen.rows(m, kind, "base", None, "mpc-fmcbf"))
            apf = [R.mean_clearance(gen.rows(m, kind, "gamma-match", g, "mpc-apfcbf"))
                   for g in S.GAMMA_MATCH.values]
            L.append(f"- {kind}: {R.gamma_match(target, S.GAMMA_MATCH.values, apf)}")
        L.append("")
    cross = built["crossing"]
    if cross is not None:
        sw = cross.sweeps[0]
        L += [f"## Crossing movers: `moving_prediction` ({len(plan.seeds)} `crossing` worlds)",
              "", *R.crossing_table(cross, m, sw), ""]
    else:
        L += ["## Crossing movers", "", "Not run: this build lacks "
              + " and ".join(built.get("crossing_missing", [])) + ".", ""]
    return L
