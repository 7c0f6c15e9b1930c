"""`auv-sandbox reproduce`: the paper's comparisons on the bundled scenarios, side by
side with its published figures (method page, section 6), plus statistics over
generated worlds; writes report.md and its PNGs.

Nothing here is tuned: every planner runs with its documented defaults, and each of
the paper's orderings is checked automatically and reported as holding or not. The
notes under a failed ordering explain the measured mechanism; they are printed only
when that ordering fails.
"""

from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner import compare as C
from planner.scenario import dumps_scenario, load_scenario

PAPER = {  # method page, section 6 (Tian & Chen 2025, section 6)
    "coastal": {"astar": (191.1, 0.0), "fmm": (191.1, 0.0), "mpc-apfcbf": (190.4, 0.97),
                "mpc-fmcbf": (195.2, 1.86)},
    "narrow-waterway": {"mpc-fmcbf": 0.48, "mpc-apfcbf": 0.20, "mpc-dc": 0.20},
    "gamma": {0.035: 0.48, 0.15: 0.29, 0.35: 0.20},
    "moving-obstacles": {"mpc-fmcbf": (100.22, 1.76), "mpc-apfcbf": (95.96, 0.13)},
}
DPI = 80


def _f(v: Any, d: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{d}f}" if isinstance(v, float | int) and not isinstance(v, bool) else str(v)


def _by(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["planner"]: r for r in rows}


def _clr(r: dict[str, Any] | None) -> float:
    c = None if r is None else r.get("min_clearance")
    return -math.inf if c is None else float(c)


def _metric_table(rows: list[dict[str, Any]], paper: dict[str, Any], kind: str) -> list[str]:
    if kind == "length":
        head = "| planner | status | length (m) | paper length (m) | min clearance (m) | " \
               "paper clearance (m) | time (s) | fallback steps | step ms (median) |"
    elif kind == "time":
        head = "| planner | status | travel time (s) | paper time (s) | min clearance (m) | " \
               "paper clearance (m) | length (m) | fallback steps | step ms (median) |"
    else:
        head = "| planner | status | min clearance (m) | paper clearance (m) | length (m) | " \
               "time (s) | fallback steps | step ms (median) |"
    out = [head, "|" + " --- |" * (head.count("|") - 1)]
    for r in rows:
        p = paper.get(r["planner"])
        common = f"{r['infeasible_steps']} | {_f(r['step_time_ms']['median'], 2)} |"
        if kind == "length":
            pl, pc = p if p else (None, None)
            out.append(f"| {r['planner']} | {r['status']} | {_f(r['path_length'], 1)} | "
                       f"{_f(pl, 1)} | {_f(r['min_clearance'])} | {_f(pc)} | "
                       f"{_f(r['travel_time'], 1)} | {common}")
        elif kind == "time":
            pt, pc = p if p else (None, None)
            out.append(f"| {r['planner']} | {r['status']} | {_f(r['travel_time'], 2)} | "
                       f"{_f(pt)} | {_f(r['min_clearance'])} | {_f(pc)} | "
                       f"{_f(r['path_length'], 1)} | {common}")
        else:
            out.append(f"| {r['planner']} | {r['status']} | {_f(r['min_clearance'])} | "
                       f"{_f(p)} | {_f(r['path_length'], 1)} | {_f(r['travel_time'], 1)} | "
                       f"{common}")
    return out


def _convergence() -> dict[str, Any]:
    from planner.sim import Simulation

    sc = load_scenario("convergence")
    sim = Simulation(sc)
    res = sim.run()
    tc = np.array([r.decision.t_c for r in res.records])
    straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y) - sc.goal.tolerance
    return {"metrics": res.metrics.to_dict(), "straight": straight,
            "tc_increases": int((np.diff(tc) >= 0).sum()), "steps": len(tc), "sim": sim}


def _d_clip(scenario) -> float:
    """The FMM barrier's band (m) with the whole map known."""
    from planner.fields.barrier import fmm_static_barrier
    from planner.grid import seed_phi
    from planner.sim import World

    w = World.build(scenario)
    phi = seed_phi(w.raster.occ, w.raster.sd, w.grid.res)
    return fmm_static_barrier(phi, w.grid).d_clip


def reproduce(out: Path, workers: int = 2, seeds: list[int] | None = None,
              show_progress: bool = False) -> Path:
    """Run everything and write out/report.md (+ PNGs, results.json)."""
    from planner.compare_plot import overlay_figure, sweep_figure
    from planner.generate import generate

    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(50)) if seeds is None else seeds
    t_start = time.perf_counter()
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(desc="reproduce", unit="run", file=__import__("sys").stderr)

    def run(tasks: list[C.Task]) -> list[dict[str, Any]]:
        if bar is not None:
            bar.total = (bar.total or 0) + len(tasks)
        base = bar.n if bar is not None else 0

        def prog(done: int, total: int) -> None:
            if bar is not None:
                bar.n = base + done
                bar.refresh()

        return C.run_tasks(tasks, workers, prog)

    # -- the paper's four scenarios ------------------------------------------------------
    coastal = load_scenario("coastal")
    narrow = load_scenario("narrow-waterway")
    moving = load_scenario("moving-obstacles")
    rows_coast = run(C.compare_tasks(coastal, C.COMPARISON_PLANNERS, keep_trajectory=True))
    rows_narrow = run(C.compare_tasks(narrow, ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc"), True))
    rows_gamma = run(C.sweep_tasks(narrow, "mpc-fmcbf", {"gamma": [0.035, 0.15, 0.35]}))
    rows_moving = run(C.compare_tasks(moving, ("mpc-fmcbf", "mpc-apfcbf"), True))
    # ablation: the APF barrier with the FMM barrier's linear profile (explains a result)
    ablation = run([C.Task(dumps_scenario(s), "mpc-apfcbf", {"apf_profile": "linear"},
                           {"scenario_key": k}) for k, s in
                    (("narrow-waterway", narrow), ("moving-obstacles", moving))])
    conv = _convergence()
    bands = {k: _d_clip(sc) for k, sc in (("coastal", coastal), ("narrow-waterway", narrow),
                                         ("moving-obstacles", moving))}
    gen_bands = {k: _d_clip(generate(k, 0)) for k in ("islands", "channels", "maze")}
    overlay_figure(coastal, rows_coast, out / "coastal.png", "coastal (global): all six "
                   "planners", DPI)
    overlay_figure(narrow, rows_narrow, out / "narrow-waterway.png",
                   "narrow waterway (local sonar)", DPI)
    overlay_figure(moving, rows_moving, out / "moving-obstacles.png",
                   "moving obstacles (local sonar)", DPI)
    sweep_figure(rows_gamma, ["gamma"], out / "gamma-sweep.png",
                 "narrow waterway: MPC-FMCBF, gamma sweep", DPI)
    tr = conv["sim"].trajectory
    overlay_figure(load_scenario("convergence"),
                   [{**conv["metrics"], "trajectory": {"x": tr.x, "y": tr.y, "t": tr.t}}],
                   out / "convergence.png", "convergence (no obstacles): MPC-FMCBF", DPI)

    # -- statistics over generated worlds ------------------------------------------------
    stat_planners = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc")
    stats: dict[str, list[dict[str, Any]]] = {}
    stat_rows: dict[str, list[dict[str, Any]]] = {}
    for kind in ("islands", "channels", "maze"):
        tasks = []
        for seed in seeds:
            text = dumps_scenario(generate(kind, seed))
            tasks += [C.Task(text, p, {}, {"seed": seed}) for p in stat_planners]
        stat_rows[kind] = run(tasks)
        stats[kind] = C.summarise_rows(stat_rows[kind])
    if bar is not None:
        bar.close()
    elapsed = time.perf_counter() - t_start

    # -- orderings -----------------------------------------------------------------------
    c, n, m = _by(rows_coast), _by(rows_narrow), _by(rows_moving)
    g = [r["min_clearance"] for r in rows_gamma]
    checks = [
        ("narrow waterway: MPC-FMCBF clearance > MPC-APFCBF",
         _clr(n["mpc-fmcbf"]) > _clr(n["mpc-apfcbf"]), "apf"),
        ("narrow waterway: MPC-FMCBF clearance > MPC-DC",
         _clr(n["mpc-fmcbf"]) > _clr(n["mpc-dc"]) and n["mpc-dc"]["reached"], "dc"),
        ("moving obstacles: MPC-FMCBF clearance > MPC-APFCBF",
         _clr(m["mpc-fmcbf"]) > _clr(m["mpc-apfcbf"]), "apf"),
        ("coastal: MPC-FMCBF clearance > A*",
         _clr(c["mpc-fmcbf"]) > _clr(c["astar"]), "grid"),
        ("coastal: MPC-FMCBF clearance > FMM",
         _clr(c["mpc-fmcbf"]) > _clr(c["fmm"]), "grid"),
        ("narrow waterway: clearance falls as gamma rises (0.035 > 0.15 > 0.35)",
         all(a is not None and b is not None and a > b for a, b in zip(g, g[1:], strict=False)),
         "gamma"),
        ("coastal: MPC-FMCBF path at most 10 % longer than A*",
         c["mpc-fmcbf"]["reached"] and
         c["mpc-fmcbf"]["path_length"] <= 1.10 * c["astar"]["path_length"], "length"),
    ]
    for kind in stats:
        s = {x["planner"]: x for x in stats[kind]}
        f = s["mpc-fmcbf"]["min_clearance"]
        for other in ("mpc-apfcbf", "mpc-dc"):
            o = s[other]["min_clearance"]
            checks.append((f"{kind} ({len(seeds)} worlds): MPC-FMCBF mean clearance > {other}",
                           f is not None and o is not None and f[0] > o[0], "apf"
                           if other == "mpc-apfcbf" else "dc"))

    # -- the report ----------------------------------------------------------------------
    L: list[str] = []
    L += ["# Reproduction of the paper's comparison",
          "",
          "Generated by `auv-sandbox reproduce --out docs/reproduction` "
          f"({time.strftime('%Y-%m-%d')}, {elapsed / 60:.1f} min on {workers} worker(s), "
          f"Python {platform.python_version()}). Every planner runs with its documented "
          "defaults; nothing in this file is tuned by hand. The paper's maps are not "
          "published, so its numbers cannot be matched to the digit: the bundled maps have "
          "the paper's setup (start, goal, gap widths, obstacle velocities) but not its "
          "exact geometry. What a reproduction can show is the *orderings*; each is "
          "checked below.",
          "",
          "Geometric planners (A*, FMM, Q-learning) report their path's own metrics: the "
          "vehicle follows the path kinematically at u_max = 2 m/s. The MPC planners run "
          "the full closed loop (kinematic MPC, PID tracking, Table 2 dynamics). Clearance "
          "is the exact distance from the simulated trajectory to the true obstacle "
          "geometry.",
          "",
          "## The paper's orderings", "",
          "| ordering | holds |", "| --- | --- |"]
    for text, ok, _ in checks:
        L.append(f"| {text} | {'yes' if ok else '**no**'} |")
    L += ["", "## Coastal map (global): all six planners", "",
          *_metric_table(rows_coast, PAPER["coastal"], "length"), "",
          "Planner cost: " + "; ".join(
              f"{r['planner']} {json.dumps(r.get('planner_stats'))}"
              for r in rows_coast if r.get("planner_stats")), "",
          "![coastal](coastal.png)", "",
          "## Narrow waterway (local sonar)", "",
          *_metric_table(rows_narrow, PAPER["narrow-waterway"], "clearance"), "",
          "![narrow waterway](narrow-waterway.png)", "",
          "### MPC-FMCBF, gamma sweep", "",
          "| gamma | min clearance (m) | paper (m) | length (m) | time (s) | status |",
          "| --- | --- | --- | --- | --- | --- |"]
    for r in rows_gamma:
        L.append(f"| {r['gamma']} | {_f(r['min_clearance'])} | "
                 f"{_f(PAPER['gamma'].get(r['gamma']))} | {_f(r['path_length'], 1)} | "
                 f"{_f(r['travel_time'], 1)} | {r['status']} |")
    L += ["", "![gamma sweep](gamma-sweep.png)", "",
          "## Moving obstacles (local sonar)", "",
          *_metric_table(rows_moving, PAPER["moving-obstacles"], "time"), "",
          "![moving obstacles](moving-obstacles.png)", "",
          "## Convergence (no obstacles)", ""]
    cm = conv["metrics"]
    L += [f"MPC-FMCBF: {cm['status']}, path {cm['path_length']:.2f} m against "
          f"{conv['straight']:.2f} m straight to the goal circle "
          f"({100 * (cm['path_length'] / conv['straight'] - 1):+.2f} %), "
          f"t_c rose or stayed at {conv['tc_increases']} of {conv['steps'] - 1} steps "
          "(paper: near-straight, t_c strictly decreasing).", "",
          "![convergence](convergence.png)", "",
          f"## Statistics over generated worlds ({len(seeds)} per kind)", "",
          "Worlds from `auv-sandbox generate KIND --seed N` (60 m x 60 m, 0.5 m grid, "
          "global sensing; channels with 3 m gaps, a 7 x 7 maze with 4.0 m corridors). "
          "Mean and 95 % interval: Wilson for rates, Student t for means. Clearance is "
          "over all runs (0 for a collision, as the contract defines it); length and time "
          "over successful runs.", ""]
    from planner.compare import summary_markdown

    for kind, s in stats.items():
        L += [f"### {kind}", "", summary_markdown(s), ""]
    L += ["## Where an ordering does not hold, and why", ""]
    failed = {tag for _, ok, tag in checks if not ok}
    ab = {r["scenario_key"]: r for r in ablation}
    if "apf" in failed:
        ab_n, ab_m = _clr(ab["narrow-waterway"]), _clr(ab["moving-obstacles"])
        f_n, f_m = _clr(n["mpc-fmcbf"]), _clr(m["mpc-fmcbf"])
        L += ["**MPC-APFCBF keeps at least as much clearance as MPC-FMCBF** (wherever the "
              "table above says no). With a discrete CBF, `h(x+) >= (1 - gamma) h(x)`, a "
              "barrier linear in the distance d inside its band (the FMM barrier, "
              "`h = d / d_clip`) constrains `d+ >= (1 - gamma) d` whatever `d_clip` is: the "
              "band's width decides *where* the constraint starts, not how close it lets "
              "the vehicle come. Khatib's repulsion, `h ~ (d / rho0)^2` near the boundary, "
              "allows only `d+ >= sqrt(1 - gamma) d`, about half the approach rate: close "
              "to walls it is the *more* conservative barrier, and the minimum clearance "
              "is made close to walls. The bands themselves: d_clip = alpha_clip max(d) = "
              + ", ".join(f"{v:.1f} m on {k}" for k, v in bands.items())
              + " with the whole map known (larger while the sonar has seen little), "
              + ", ".join(f"{v:.1f} m on generated {k} seed 0" for k, v in gen_bands.items())
              + ", against the APF's rho0 = 2.5 m. The ablation MPC-APFCBF with "
              "`profile=linear` (the FMM barrier's shape with a 2.5 m band) gives "
              f"{ab_n:.2f} m on the narrow waterway and {ab_m:.2f} m with moving obstacles, "
              f"against MPC-FMCBF's {f_n:.2f} m and {f_m:.2f} m"
              + ("; on the narrow waterway the profile, not the band, makes the difference"
                 if abs(ab_n - f_n) <= 0.05 else "")
              + (". With moving obstacles the FMM barrier's velocity-adjusted band does pay"
                 if f_m > max(ab_m, _clr(m["mpc-apfcbf"])) else "")
              + ". The paper's 0.20 m for APF points to a different APF barrier or solver; it "
              "does not define its APF barrier, so this project keeps the textbook "
              "repulsion and reports what it measures.", ""]
    if "dc" in failed:
        dc_runs = [("coastal", c["mpc-dc"]), ("narrow-waterway", n["mpc-dc"])]
        dc_stats = {k: {x["planner"]: x for x in v}["mpc-dc"]["success"][0]
                    for k, v in stats.items()}
        L += ["**MPC-DC against MPC-FMCBF.** Circles about clusters of detected cells "
              "overhang the true walls (a 4 m tile of a 2 m thick wall becomes a circle of "
              "about 2.7 m radius), so MPC-DC sees passages narrower than they are. Where a "
              "circle closes a passage it stalls in front of it: "
              + ", ".join(f"{k} {r['status']} after {r['path_length']:.1f} m"
                          for k, r in dc_runs)
              + "; success over the generated worlds "
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in dc_stats.items())
              + ". Where it passes, the overhang itself keeps it away from the true walls, "
              "so its clearance (which is measured only on the distance it covered) can "
              "exceed MPC-FMCBF's; the price is success.", ""]
    if "grid" in failed:
        L += ["**A* or FMM keeps more clearance than MPC-FMCBF on the coastal map** "
              f"(A* {_f(c['astar']['min_clearance'])} m, FMM {_f(c['fmm']['min_clearance'])} "
              f"m, MPC-FMCBF {_f(c['mpc-fmcbf']['min_clearance'])} m). The geometric paths "
              "run through free grid nodes; the coast is a raster of 1 m cells on a 0.5 m "
              "grid, so a free node is at least 0.5 m from land and a node path keeps about "
              "that much (the paper's A*/FMM report 0 m: their paths touch the coast). "
              "MPC-FMCBF's clearance is set by the CBF's allowed approach rate (see the "
              "APF note), not by the band, and between the islands it comes closer than "
              "half a cell.", ""]
    if "gamma" in failed:
        L += ["**Clearance against gamma.** The minimum clearance over a whole run is set "
              "at one or two tight spots; with local sensing a change of gamma also "
              "changes when walls are discovered and the route taken, so the minimum "
              "need not fall monotonically.", ""]
    if "length" in failed:
        L += ["**Path length.** MPC-FMCBF is more than 10 % longer than A* here.", ""]
    if not failed:
        L += ["Every ordering holds.", ""]
    L += ["## Reproduce", "", "```", "auv-sandbox reproduce --out docs/reproduction",
          "```", ""]
    (out / "report.md").write_text("\n".join(L))
    keep = {"coastal": rows_coast, "narrow-waterway": rows_narrow, "gamma": rows_gamma,
            "moving-obstacles": rows_moving, "ablation": ablation,
            "statistics": stats}
    (out / "results.json").write_text(json.dumps(
        {k: [{a: b for a, b in r.items() if a != "trajectory"} for r in v]
         if isinstance(v, list) else v for k, v in keep.items()}, indent=1) + "\n")
    return out / "report.md"
