"""`auv-sandbox reproduce`: the paper's comparisons on the bundled scenarios beside its
published figures, verdicts on success, safety and time together, the fronts at matched
conservativeness, and a sensitivity study of the paper's orderings (docs/comparison.md,
"reproduce").

Nothing here is tuned: every planner runs with its documented defaults except for the
one parameter a sweep changes. Every figure and sentence of the report comes from the
runs it describes; the runs are `planner.studies.compare.Task`s on the process pool.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.contract.scenario import load_scenario
from planner.studies import bundled as B
from planner.studies import compare as C
from planner.studies import fronts as F
from planner.studies import headline as H
from planner.studies import machine, stats
from planner.studies import report as R
from planner.studies import sensitivity as S
from planner.studies.investigate import Investigation
from planner.studies.noise import NoiseStudy

PAPER = {  # method page, section 6 (Tian & Chen 2025, section 6)
    "coastal": {"astar": (191.1, 0.0), "fmm": (191.1, 0.0), "qlearning": (None, 0.0),
                "mpc-apfcbf": (190.4, 0.97), "mpc-fmcbf": (195.2, 1.86)},
    "narrow-waterway": {"mpc-fmcbf": 0.48, "mpc-apfcbf": 0.20, "mpc-dc": 0.20},
    "gamma": {0.035: 0.48, 0.15: 0.29, 0.35: 0.20},
    "moving-obstacles": {"mpc-fmcbf": (100.22, 1.76), "mpc-apfcbf": (95.96, 0.13)},
}
KINDS = ("islands", "channels", "maze")
ORDERINGS = (  # the paper's orderings on its scenarios, with its figures
    R.Ordering("coastal", "mpc-fmcbf", "mpc-apfcbf", "1.86 > 0.97"),
    R.Ordering("coastal", "mpc-fmcbf", "astar", "1.86 > 0"),
    R.Ordering("coastal", "mpc-fmcbf", "fmm", "1.86 > 0"),
    R.Ordering("narrow-waterway", "mpc-fmcbf", "mpc-apfcbf", "0.48 > 0.20"),
    R.Ordering("narrow-waterway", "mpc-fmcbf", "mpc-dc", "0.48 > 0.20"),
    R.Ordering("moving-obstacles", "mpc-fmcbf", "mpc-apfcbf", "1.76 > 0.13"),
)
SCENARIO_PLANNERS = {"coastal": C.COMPARISON_PLANNERS,
                     "narrow-waterway": C.COMPARISON_PLANNERS,
                     "moving-obstacles": ("mpc-fmcbf", "mpc-apfcbf")}
FRONT_SCENARIOS = ("coastal", "narrow-waterway")
GEOMETRIC = ("astar", "fmm", "qlearning")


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
    jitter: int = S.JITTER_N  # jittered starts per bundled scenario
    noise_seeds: int = 10  # worlds per kind run again with CasADi (the margins)
    fronts: bool = True
    extra_planners: Sequence[str] = GEOMETRIC  # at their defaults on every generated world

    def to_json(self) -> dict[str, Any]:
        """The plan as results.json keeps it (the sweeps by name)."""
        return {"seeds": list(self.seeds), "kinds": list(self.kinds),
                "sweeps": [sw.name for sw in self.sweeps], "gen_options": self.gen_options,
                "crossing": self.crossing, "bundled": self.bundled, "figures": self.figures,
                "jitter": self.jitter, "noise_seeds": self.noise_seeds, "fronts": self.fronts,
                "extra_planners": list(self.extra_planners)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Plan:
        """The plan of a results.json (`to_json`); ValueError naming an unknown sweep."""
        known = {sw.name: sw for sw in S.default_sweeps()}
        bad = [n for n in d.get("sweeps", []) if n not in known]
        if bad:
            raise ValueError(f"plan.sweeps: unknown sweep(s) {bad} (known: {sorted(known)})")
        return cls(seeds=tuple(d["seeds"]), kinds=tuple(d["kinds"]),
                   sweeps=[known[n] for n in d.get("sweeps", known)],
                   gen_options=dict(d.get("gen_options", {})),
                   crossing=d.get("crossing", True), bundled=d.get("bundled", True),
                   figures=d.get("figures", True), jitter=d.get("jitter", S.JITTER_N),
                   noise_seeds=d.get("noise_seeds", 10), fronts=d.get("fronts", True),
                   extra_planners=tuple(d.get("extra_planners", GEOMETRIC)))

    @classmethod
    def quick(cls, seeds: Sequence[int] | None = None) -> Plan:
        """The same matrix on 5 worlds per kind, 5 jittered starts, 2 noise worlds."""
        return cls(seeds=tuple(list(seeds or range(50))[:5]), jitter=5, noise_seeds=2)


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


def build(plan: Plan, m: S.Matrix, workers: int = 1) -> dict[str, Any]:
    """Every study of the plan, its tasks added to `m` (nothing runs yet)."""
    from planner.worlds.generate import KINDS as GEN_KINDS
    from planner.worlds.generate import generate

    built: dict[str, Any] = {"scenarios": {}, "investigation": None, "fronts": None}
    if plan.bundled:
        for name, planners in SCENARIO_PLANNERS.items():
            sweeps = S.sweeps_for(planners, plan.sweeps)
            if name == "moving-obstacles":
                sweeps += S.sweeps_for(planners, [S.MOVING_PREDICTION])
            needed = {x for o in ORDERINGS if o.where == name for x in (o.a, o.b)}
            st = S.ScenarioStudy(name, load_scenario(name), planners, sweeps,
                                 needed=[p for p in planners if p in needed],
                                 jitter=plan.jitter)
            st.build(m)
            built["scenarios"][name] = st
        inv = Investigation(built["scenarios"])
        inv.build(m)
        built["investigation"] = inv
    verdict_sweeps = S.sweeps_for(S.MPCS, plan.sweeps)
    gen = S.GeneratedStudy(plan.kinds, plan.seeds,
                           verdict_sweeps + S.sweeps_for(S.MPCS, [S.GAMMA_MATCH]),
                           gen_options=dict(plan.gen_options),
                           extra_planners=tuple(plan.extra_planners))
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
    noise = NoiseStudy(plan.noise_seeds)
    noise.build(m, gen, built["scenarios"])
    built["noise"] = noise
    if plan.fronts:
        scs = {k: built["scenarios"][k].scenario for k in FRONT_SCENARIOS
               if k in built["scenarios"]}
        built["fronts"] = H.Fronts.build(m, gen, scs, S.sweeps_for(S.MPCS, F.front_sweeps()))
    return built


def reproduce(out: Path, workers: int = 2, seeds: list[int] | None = None,
              show_progress: bool = False, quick: bool = False,
              plan: Plan | None = None) -> Path:
    """Run everything and write out/report.md (+ PNGs, results.json)."""
    if plan is None:
        plan = Plan.quick(seeds) if quick else Plan(
            seeds=tuple(seeds) if seeds is not None else tuple(range(50)))
    out.mkdir(parents=True, exist_ok=True)
    t_start, cpu0 = time.perf_counter(), _cpu()
    m = S.Matrix()
    with machine.LoadSampler() as load:
        built = build(plan, m, workers)
        run, bar = _runner(workers, show_progress)
        try:
            m.run(run)
            conv = B.convergence() if plan.bundled else None
        finally:
            if bar is not None:
                bar.close()
    elapsed = time.perf_counter() - t_start
    meta = {"date": time.strftime("%Y-%m-%d"), "wall_time_s": round(elapsed, 1),
            "cpu_s": round(_cpu() - cpu0, 1), "workers": workers,
            "machine": machine.describe(), "loads": load.samples,
            "load_period_s": load.period}
    (out / "results.json").write_text(json.dumps({  # first: the runs survive a report bug
        "plan": plan.to_json(), **meta, "runs": [
            {"key": list(k), **{a: b for a, b in r.items() if a != "trajectory"}}
            for k, r in m.rows.items()]}, indent=1) + "\n")
    L = _report(plan, m, built, conv, out, meta)
    (out / "report.md").write_text("\n".join(L) + "\n")
    return out / "report.md"


def rerender(out: Path, results: Path, workers: int = 2, plan: Plan | None = None) -> Path:
    """report.md again from a study's results.json: the same rows, by key (the text
    changes, not the runs). Only the runs a figure draws are re-run, for their
    trajectories; a re-run whose row differs from the stored one beyond the wall-clock
    keys raises RuntimeError (the simulation is deterministic)."""
    from planner.sim.run import deterministic

    data = json.loads(Path(results).read_text())
    if "plan" not in data or "runs" not in data:
        raise ValueError("not a results.json of `auv-sandbox reproduce` (no plan or runs)")
    plan = plan or Plan.from_json(data["plan"])
    m = S.Matrix()
    built = build(plan, m, workers)
    rows = {tuple(r["key"]): {a: b for a, b in r.items() if a != "key"} for r in data["runs"]}
    missing = [k for k in m.tasks if k not in rows]
    if missing:
        raise ValueError(f"{results}: {len(missing)} runs of the study are missing, "
                         f"e.g. {missing[0]}")
    m.rows.update({k: rows[k] for k in m.tasks})
    redo = [k for k, t in m.tasks.items() if t.keep_trajectory] if plan.figures else []
    for k, r in zip(redo, C.run_tasks([m.tasks[k] for k in redo], workers), strict=True):
        if deterministic({a: b for a, b in r.items() if a != "trajectory"}) != \
                deterministic(m.rows[k]):
            raise RuntimeError(f"re-run of {k} differs from {results}")
        m.rows[k] = {**m.rows[k], "trajectory": r["trajectory"]}
    conv = B.convergence() if plan.bundled else None
    out.mkdir(parents=True, exist_ok=True)
    L = _report(plan, m, built, conv, out, data)
    (out / "report.md").write_text("\n".join(L) + "\n")
    return out / "report.md"


def _header(plan: Plan, m: S.Matrix, meta: dict[str, Any], margins: stats.Margins,
            family: int) -> list[str]:
    from planner.studies.sensitivity import planner_defaults

    u_max = planner_defaults("astar")["u_max"]
    load = machine.load_sentence(list(meta.get("loads") or []))
    return [
        "# Reproduction of the paper's comparison: verdicts on success, safety and time, "
        "and how far its orderings depend on our choices", "",
        f"Generated by `auv-sandbox reproduce` ({meta.get('date', '-')}, "
        f"{meta['wall_time_s'] / 60:.1f} min wall time for {len(m.rows)} runs on "
        f"{meta['workers']} worker(s)). Machine, as measured: "
        f"{machine.machine_sentence(meta.get('machine') or {})}"
        + (f"; {load}, sampled every {meta.get('load_period_s', 10):g} s" if load else "")
        + ". " + R.study_cost(m.rows, meta.get("cpu_s"), meta["workers"])
        + " Every planner runs with its documented defaults except the one parameter a "
        "sweep changes. The paper's maps are not published, so its numbers cannot be "
        "matched to the digit; what a reproduction can test is its *orderings*.", "",
        f"Geometric planners (A*, FMM, Q-learning) follow their path kinematically at "
        f"u_max = {u_max:g} m/s; the MPC planners run the full closed loop (kinematic MPC, "
        "PID tracking, Table 2 dynamics). Clearance is the exact distance from the "
        "simulated trajectory to the true obstacles.", "",
        "**Unfinished runs (one rule, in every table and verdict).** A run *succeeds* when "
        "it reaches the goal without a collision. A run that collided, stalled (no "
        f"progress of T_C for {S.STALL_S:g} s) or timed out has no clearance, length or "
        "travel time: it counts only in the success and collision rates.", "",
        "**Verdicts.** Two planners on the same worlds (a generated kind's worlds, paired "
        "by seed; a bundled scenario's jittered starts, paired by start) are compared on "
        "four criteria: success and collisions by McNemar's exact test on the worlds where "
        "exactly one of them succeeded (collided); clearance and travel time by the mean "
        "paired difference on the worlds both succeeded on, with a Student-t 95 % interval "
        f"and the paired t test. Holm's correction runs over the whole family ({family} "
        f"tests). A criterion favours a planner when its Holm-adjusted p < {stats.ALPHA:g} "
        "and its effect (unrounded) is at least the practical margin; a pair is *A dominates B* "
        "(something favours A, nothing B), a *trade-off* (something favours each: gains "
        "for costs) or *no difference*. The margins are the solver noise: "
        f"{margins.clearance:g} m of clearance and {margins.time:g} s of travel time, "
        f"{margins.how} (table below); a difference in the rates needs no margin. The "
        "clearance-only view of the earlier reports stays as the last column (paired "
        "clearance interval above 0: A more; below: B more; across: tie).", ""]


def _report(plan: Plan, m: S.Matrix, built: dict[str, Any], conv: dict[str, Any] | None,
            out: Path, meta: dict[str, Any]) -> list[str]:
    gen: S.GeneratedStudy = built["generated"]
    res0 = float(plan.gen_options.get("resolution", 0.5))
    sts: dict[str, S.ScenarioStudy] = built["scenarios"]
    inv: Investigation | None = built["investigation"]
    noise: NoiseStudy = built["noise"]
    margins, noise_fig = noise.margins(m)
    pl = H.places(m, sts, gen, built["crossing"])
    comps, family = H.comparisons(pl, margins)
    L = _header(plan, m, meta, margins, family)
    L += ["## Verdicts", "", H.verdict_counts(comps), "", *H.verdict_table(comps, pl), "",
          *R.stopped_early(m.rows, C.WALL_LIMIT_S, S.STALL_S)]
    if built["fronts"] is not None:
        L += built["fronts"].section(m, margins, out if plan.figures else None)
    places = [*sts, *gen.kinds]
    L += ["## Solver noise: the practical margins", "",
          f"Each MPC planner's default run again with `solver=casadi` on the first "
          f"{plan.noise_seeds} worlds of each kind" + (" and on the bundled scenarios"
                                                       if sts else "")
          + f": {noise_fig['pairs']} pairs, {noise_fig['both_succeeded']} succeeded with "
          f"both solvers. The margins are the {100 * noise_fig['quantile']:.0f}th "
          "percentiles of |sampled - CasADi|: clearance "
          f"{margins.clearance:g} m (median {noise_fig['clearance']['median'] or 0:.3f} m), "
          f"travel time {margins.time:g} s (median {noise_fig['time']['median'] or 0:.2f} s).",
          "", *noise.table(m, places), ""]
    measured: list[R.Measured] = []
    extra: list[tuple[str, str, str]] = []
    for o in ORDERINGS:
        if o.where in sts:
            st = sts[o.where]
            measured.append(R.measure_scenario(o, st, m, st.sweeps, margins.clearance))
    if inv is not None:
        inv.margin_m, inv.margin_s = margins.clearance, margins.time
        extra += inv.extra_orderings(m)
    gen_measured = [R.measure_generated(R.Ordering(k, "mpc-fmcbf", b), gen, m,
                                        built["verdict_sweeps"], res0)
                    for k in plan.kinds for b in ("mpc-apfcbf", "mpc-dc")]
    cross = built["crossing"]
    if cross is not None:
        gen_measured += [R.measure_generated(R.Ordering("crossing", "mpc-fmcbf", b), cross, m,
                                             cross.sweeps, res0)
                         for b in ("mpc-apfcbf", "mpc-dc")]
    if measured or gen_measured:
        L += ["## The paper's orderings, clearance alone, and what they depend on", "",
              "The clearance-only view along every sweep (the sensitivity study). At the "
              f"defaults a bundled scenario's ordering is paired over its {plan.jitter} "
              "jittered starts (mean [95 % interval]); along a sweep it is one run each "
              f"from the scenario's own start, a tie within {margins.clearance:g} m.", ""]
    if measured:
        L += [*R.orderings_table(measured, extra), ""]
    if gen_measured:
        L += [f"Over generated worlds ({len(plan.seeds)} per kind; not orderings the paper "
              "reports, the same comparison on many maps):", "",
              *R.orderings_table(gen_measured), ""]
    L += ["### Each ordering at each swept value", "",
          *R.sweep_detail(measured + gen_measured), ""]
    if inv is not None:
        L += B.scenario_sections(m, sts, conv, out, plan.figures, PAPER)

        def gamma_figure(rows: list[dict[str, Any]]) -> list[str]:
            from planner.studies.compare_plot import sweep_figure

            sweep_figure(rows, ["gamma"], out / "gamma-sweep.png",
                         "narrow waterway: MPC-FMCBF, gamma sweep", B.DPI)
            return ["![gamma sweep](gamma-sweep.png)", ""]

        L += inv.sections(m, PAPER, gamma_figure if plan.figures else None)
    L += B.qlearning_section(m, sts, gen)
    if built["fronts"] is not None:
        L += built["fronts"].dc_section(m)
    L += B.method_figures(m, sts, built["crossing"])
    L += _generated_sections(plan, m, gen, built, res0)
    L += ["## What the study cost", "", "Per planner, every run of the study (wall times on "
          "this machine at its load; the real-time factor is simulated over wall time):", "",
          *R.cost_table(m.rows), ""]
    L += ["## Reproduce", "", "```", f"{command(plan)}   # this report",
          "auv-sandbox reproduce --out docs/reproduction   # the full study (the default plan)",
          "auv-sandbox reproduce --quick --out /tmp/repro   # 5 worlds per kind, 5 jittered "
          "starts", "```"]
    return L


def command(plan: Plan) -> str:
    """The command line that runs this plan again, read from the plan (a plan the command
    line cannot express, a test's, is named as such)."""
    seeds = list(plan.seeds)
    default, quick = Plan(seeds=tuple(seeds)), Plan.quick(seeds)
    same = plan.to_json()  # by value: a plan read back from results.json holds lists
    flag = ("" if same == default.to_json() else " --quick" if same == quick.to_json()
            else None)
    if flag is None:
        return "# a plan of the Python API (planner.studies.reproduce.Plan), not a command line"
    if seeds != list(range(len(seeds))) or (len(seeds) != 50 and not flag):
        contiguous = seeds == list(range(seeds[0], seeds[-1] + 1)) if seeds else False
        flag += (f" --seeds {seeds[0]}..{seeds[-1]}" if contiguous
                 else " --seeds " + ",".join(map(str, seeds)))
    return "auv-sandbox reproduce" + flag + " --out docs/reproduction"


def _generated_sections(plan: Plan, m: S.Matrix, gen: S.GeneratedStudy, built,
                        res0: float) -> list[str]:
    L = [f"## Generated worlds ({len(plan.seeds)} per kind)", "",
         _generator_sentence(gen) + " Success over all runs; clearance, length and time "
         "over the successful runs (the one rule).", ""]
    for kind in plan.kinds:
        rows = [r for p in gen.planners for r in gen.rows(m, kind, "base", None, p)]
        L += [f"### {kind}", "", C.summary_markdown(C.summarise_rows(rows)), "",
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
              "clearance over the successful runs:", ""]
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


def _generator_sentence(gen: S.GeneratedStudy) -> str:
    """What the generated worlds were, read from the worlds themselves."""
    parts = []
    for kind in gen.kinds:
        ws = [w for (k, _), w in gen.worlds.items() if k == kind]
        if not ws:
            continue
        w = ws[0]
        md = w.metadata
        extra = {"channels": f", {md.get('walls')} walls with {md.get('gap')} m gaps",
                 "maze": (f", {md.get('rooms')} x {md.get('rooms')} rooms with "
                          f"{w.map.width / (2 * md.get('rooms', 1) + 1):g} m corridors")
                 }.get(kind, "")
        parts.append(f"{kind}: {w.map.width:g} m x {w.map.height:g} m, "
                     f"{w.map.resolution:g} m grid, {w.sensing.mode} sensing{extra}")
    return ("Worlds from `auv-sandbox generate KIND --seed N` (" + "; ".join(parts) + ").")
