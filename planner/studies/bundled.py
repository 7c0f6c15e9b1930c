"""The report's sections on the bundled scenarios (docs/reproduction/report.md): each
scenario's planners beside the paper's figures, from its own start and over its jittered
starts; the band d_clip the runs used; the convergence run; Q-learning's reach; MPC-DC's
two obstacle models. Every sentence is built from the runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from planner.contract.scenario import load_scenario
from planner.studies import compare as C
from planner.studies import report as R
from planner.studies import sensitivity as S
from planner.studies.stats import successful

DPI = 80
FIGURES = (("coastal", "coastal (global): all six planners"),
           ("narrow-waterway", "narrow waterway (local sonar)"),
           ("moving-obstacles", "moving obstacles (local sonar)"))


def _ok(r: dict[str, Any], key: str, d: int = 2) -> str:
    """A successful run's metric; '-' for the others (the one rule)."""
    return R.f(r.get(key), d) if successful(r) else "-"


def metric_table(st: S.ScenarioStudy, m: S.Matrix, paper: dict[str, Any], kind: str
                 ) -> list[str]:
    """From the scenario's own start: status, the paper's figures beside ours; over the
    jittered starts: success and the mean clearance and time with 95 % intervals."""
    f = R.f
    cols = {"length": ("length (m)", "paper length (m)", "min clearance (m)",
                       "paper clearance (m)", "time (s)"),
            "time": ("travel time (s)", "paper time (s)", "min clearance (m)",
                     "paper clearance (m)", "length (m)"),
            "clearance": ("min clearance (m)", "paper clearance (m)", "length (m)",
                          "time (s)")}[kind]
    jit = (f" | jittered ({st.jitter}): success | clearance (m) | time (s)"
           if st.jitter else "")
    head = ("| planner | status | " + " | ".join(cols) + " | fallback steps | step ms "
            "(median)" + jit + " |")
    out = [head, "|" + " --- |" * (head.count("|") - 1)]
    for p in st.planners:
        r = st.row(m, "base", None, p)
        pp = paper.get(p)
        tail = f"{r['infeasible_steps']} | {f(r['step_time_ms']['median'], 2)}"
        if kind == "length":
            pl, pc = pp if pp else (None, None)
            vals = (_ok(r, "path_length", 1), f(pl, 1), _ok(r, "min_clearance"), f(pc),
                    _ok(r, "travel_time", 1))
        elif kind == "time":
            pt, pc = pp if pp else (None, None)
            vals = (_ok(r, "travel_time"), f(pt), _ok(r, "min_clearance"), f(pc),
                    _ok(r, "path_length", 1))
        else:
            vals = (_ok(r, "min_clearance"), f(pp), _ok(r, "path_length", 1),
                    _ok(r, "travel_time", 1))
        if st.jitter:
            s = C.summarise_rows(st.jittered(m, p))[0]
            tail += (f" | {C.fmt_ci(s['success'], 0, pct=True)} | "
                     f"{C.fmt_ci(s['min_clearance'])} | {C.fmt_ci(s['travel_time'], 1)}")
        out.append(f"| {p} | {r['status']} | " + " | ".join(vals) + f" | {tail} |")
    return out


def convergence() -> dict[str, Any]:
    from planner.sim.simulation import Simulation

    sc = load_scenario("convergence")
    sim = Simulation(sc)
    res = sim.run()
    tc = np.array([r.decision.t_c for r in res.records])
    straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y) - sc.goal.tolerance
    return {"metrics": res.metrics.to_dict(), "straight": straight,
            "tc_increases": int((np.diff(tc) >= 0).sum()), "steps": len(tc), "sim": sim}


def scenario_sections(m: S.Matrix, sts: dict[str, S.ScenarioStudy], conv, out: Path,
                      figures: bool, paper: dict[str, Any]) -> list[str]:
    from planner.studies.compare_plot import overlay_figure

    base = {k: [st.row(m, "base", None, p) for p in st.planners] for k, st in sts.items()}
    if figures:
        for k, title in FIGURES:
            overlay_figure(sts[k].scenario, base[k], out / f"{k}.png", title, DPI)
    c = sts["coastal"]
    L = ["## Coastal map (global)", "",
         "Status, length, clearance and time from the scenario's own start (clearance, "
         "length and time of a run that did not succeed are not shown: the one rule); the "
         "last columns over the jittered starts.", "",
         *metric_table(c, m, paper["coastal"], "length"), "",
         "Planner cost: " + "; ".join(f"{r['planner']} {json.dumps(r.get('planner_stats'))}"
                                      for r in base["coastal"] if r.get("planner_stats")
                                      and r["planner"] not in S.MPCS), "",
         "![coastal](coastal.png)", "",
         "## Narrow waterway (local sonar)", "",
         *metric_table(sts["narrow-waterway"], m, paper["narrow-waterway"], "clearance"), "",
         "![narrow waterway](narrow-waterway.png)", "",
         "## Moving obstacles (local sonar)", "",
         *metric_table(sts["moving-obstacles"], m, paper["moving-obstacles"], "time"), "",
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


def qlearning_section(m: S.Matrix, sts: dict[str, S.ScenarioStudy], gen: S.GeneratedStudy
                      ) -> list[str]:
    """Q-learning with its defaults on every place it ran: success, clearance against
    A*'s and the paper's 0 m, training cost."""
    from planner.studies.sensitivity import planner_defaults

    if "qlearning" not in gen.planners and not any("qlearning" in st.planners
                                                   for st in sts.values()):
        return []
    d = planner_defaults("qlearning")
    keys = ("cell", "episodes", "max_episode_steps", "epsilon", "epsilon_min")
    L = ["## Q-learning with its defaults", "",
         "Defaults: " + ", ".join(f"`{k}` = {d[k]}" for k in keys if k in d) + ". The "
         "paper reports 0 m clearance for Q-learning, A* and FMM on the coastal map (its "
         "paths touch the obstacles); ours are measured from the true obstacles.", "",
         "| where | runs | success | Q-learning clearance (m) | A* clearance (m) | "
         "Q-learning length (m) | A* length (m) | episodes (median) | training s (median) |",
         "|" + " --- |" * 9]

    def line(where: str, q: list[dict[str, Any]], a: list[dict[str, Any]]) -> str:
        sq = C.summarise_rows(q)[0]
        sa = C.summarise_rows(a)[0] if a else None
        ep = [r["planner_stats"].get("episodes") for r in q if r.get("planner_stats")]
        tr = [r["planner_stats"].get("train_s") for r in q if r.get("planner_stats")]
        return (f"| {where} | {sq['runs']} | {C.fmt_ci(sq['success'], 0, pct=True)} | "
                f"{C.fmt_ci(sq['min_clearance'])} | "
                f"{C.fmt_ci(sa['min_clearance']) if sa else '-'} | "
                f"{C.fmt_ci(sq['path_length'], 1)} | "
                f"{C.fmt_ci(sa['path_length'], 1) if sa else '-'} | "
                f"{_median(ep, 0)} | {_median(tr, 2)} |")

    n_ok = n_all = 0
    for name, st in sts.items():
        if "qlearning" not in st.planners:
            continue
        q = st.jittered(m, "qlearning") or [st.row(m, "base", None, "qlearning")]
        a = (st.jittered(m, "astar") or [st.row(m, "base", None, "astar")]) \
            if "astar" in st.planners else []
        L.append(line(f"{name} ({'jittered' if st.jitter else 'own start'})", q, a))
        n_ok += sum(successful(r) for r in q)
        n_all += len(q)
    for kind in gen.kinds:
        if "qlearning" in gen.planners:
            q = gen.rows(m, kind, "base", None, "qlearning")
            a = gen.rows(m, kind, "base", None, "astar") if "astar" in gen.planners else []
            L.append(line(kind, q, a))
            n_ok += sum(successful(r) for r in q)
            n_all += len(q)
    return L + ["", f"Measured: Q-learning succeeded in {n_ok} of {n_all} runs.", ""]


def _median(v: list, d: int) -> str:
    v = sorted(x for x in v if x is not None)
    if not v:
        return "-"
    mid = v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])
    return f"{mid:.{d}f}"


def method_figures(m: S.Matrix, sts: dict[str, S.ScenarioStudy],
                   cross: S.GeneratedStudy | None) -> list[str]:
    """The figures docs/method.md quotes (sections 7 and 8, `moving_prediction`), from
    this study's runs: moving-obstacles with each prediction, and the collisions over the
    first 20 crossing worlds."""
    st = sts.get("moving-obstacles")
    L = ["## Figures docs/method.md quotes", ""]
    if st is not None and any(k[0] == "moving_prediction" for k in st.keys):
        cells = []
        for p in ("mpc-fmcbf", "mpc-apfcbf"):
            t, s = st.row(m, "base", None, p), st.row(m, "moving_prediction", "static", p)
            cells.append(f"{p} {_ok(t, 'min_clearance')} m translated ({t['status']}), "
                         f"{_ok(s, 'min_clearance')} m static ({s['status']})")
        L += ["`moving-obstacles`, minimum clearance by `moving_prediction` (sampled "
              "solver): " + "; ".join(cells) + ".", ""]
    if cross is not None:
        seeds = [s for s in cross.seeds if s < 20]
        parts = []
        for p in cross.base_planners:
            n = {v: sum(bool(r["collided"]) for r in cross.rows(m, "crossing",
                                                               "moving_prediction", v, p)
                        if r["seed"] < 20) for v in ("static", "translate")}
            parts.append(f"{p} {n['static']} static, {n['translate']} translate")
        L += [f"Collisions on the first {len(seeds)} `crossing` worlds (seeds "
              f"{seeds[0]}-{seeds[-1]}): " + "; ".join(parts) + ".", ""]
    return L if len(L) > 2 else []
