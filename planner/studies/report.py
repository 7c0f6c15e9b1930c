"""Markdown of the sensitivity study (docs/reproduction/report.md): the orderings with
their verdicts, the sweep tables, the crossing-world collision rates, the gamma at
which MPC-APFCBF matches MPC-FMCBF, d_clip from the runs and the robustness table.

Every sentence here is built from rows it was given; a table whose runs are missing
prints nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from planner.studies import compare as C
from planner.studies import verdict as V
from planner.studies.sensitivity import GeneratedStudy, Matrix, ScenarioStudy, Sweep

SHORT = {"mpc-fmcbf": "FMCBF", "mpc-apfcbf": "APF", "mpc-dc": "DC", "astar": "A*",
         "fmm": "FMM", "qlearning": "Q-learning"}


def f(v: Any, d: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{d}f}" if isinstance(v, float | int) and not isinstance(v, bool) else str(v)


@dataclass(frozen=True)
class Ordering:
    """'a keeps more clearance than b' on a bundled scenario or a generated kind."""

    where: str  # scenario name or generated kind
    a: str
    b: str
    paper: str = ""  # the paper's figures, when it reports this pair

    @property
    def text(self) -> str:
        return f"{self.where}: {SHORT[self.a]} clearance > {SHORT[self.b]}"


@dataclass
class Measured:
    ordering: Ordering
    default: V.Point
    verdicts: list[V.Verdict]

    @property
    def line(self) -> str:
        return V.overall(self.default, self.verdicts)


def measure_scenario(o: Ordering, st: ScenarioStudy, m: Matrix,
                     sweeps: Sequence[Sweep], tie: float = 0.0) -> Measured:
    """The ordering at the defaults over the jittered starts (paired by start, with an
    interval; the scenario's own start when it has none), and along each sweep from the
    scenario's own start (single runs, a tie below `tie` m)."""
    if st.jitter:
        d = V.paired(st.jittered(m, o.a), st.jittered(m, o.b), "default", key="jitter")
    else:
        d = V.single(st.row(m, "base", None, o.a), st.row(m, "base", None, o.b), "default",
                     tie)
    res0 = st.scenario.map.resolution
    vs = []
    for sw in sweeps:  # a bundled scenario runs a joint sweep on all its MPC planners
        if not (sw.scenario_field or sw.joint or o.a in sw.planners or o.b in sw.planners):
            continue
        pts = [V.single(st.row(m, sw.name, v, o.a), st.row(m, sw.name, v, o.b),
                        sw.resolve(v, res0), tie) for v in sw.values]
        vs.append(V.verdict(sw.name, pts, sw.unit))
    return Measured(o, d, vs)


def measure_generated(o: Ordering, gs: GeneratedStudy, m: Matrix, sweeps: Sequence[Sweep],
                      res0: float) -> Measured:
    k = o.where
    d = V.paired(gs.rows(m, k, "base", None, o.a), gs.rows(m, k, "base", None, o.b),
                 "default")
    vs = []
    for sw in sweeps:
        if not sw.covers(o.a, o.b):
            continue
        pts = [V.paired(gs.rows(m, k, sw.name, v, o.a), gs.rows(m, k, sw.name, v, o.b),
                        sw.resolve(v, res0)) for v in sw.values]
        vs.append(V.verdict(sw.name, pts, sw.unit))
    return Measured(o, d, vs)


def orderings_table(measured: Sequence[Measured], extra: Sequence[tuple[str, str, str]] = ()
                    ) -> list[str]:
    """ordering | paper | difference at the defaults | verdict; `extra` rows are
    (ordering, paper, verdict) measured elsewhere."""
    out = ["| ordering | paper | difference at the defaults (m) | verdict |",
           "| --- | --- | --- | --- |"]
    for ms in measured:
        out.append(f"| {ms.ordering.text} | {ms.ordering.paper or '-'} | "
                   f"{V.fmt_point(ms.default)} | {ms.line} |")
    for text, paper, line in extra:
        out.append(f"| {text} | {paper or '-'} | - | {line} |")
    return out


def sweep_detail(measured: Sequence[Measured]) -> list[str]:
    """Per ordering and swept parameter: the difference at each value."""
    out = ["| ordering | parameter | difference at each value (m) | verdict |",
           "| --- | --- | --- | --- |"]
    for ms in measured:
        for v in ms.verdicts:
            vals = "; ".join(f"{_val(p.value)}: {V.fmt_point(p)} ({p.state})"
                             for p in v.points)
            out.append(f"| {ms.ordering.text} | {v.param} | {vals} | {v.text} |")
    return out


def _val(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float | int) else str(v)


def generated_sweep_table(gs: GeneratedStudy, m: Matrix, sw: Sweep, res0: float
                          ) -> list[str]:
    """One sweep over generated worlds: per kind and value, each planner's success, mean
    clearance and mean travel time (successful runs) with intervals."""
    planners = [p for p in gs.base_planners
                if not (sw.joint or sw.scenario_field) or p in sw.planners]
    head = "| kind | " + sw.name + " | " + " | ".join(
        f"{SHORT[p]} success | {SHORT[p]} clearance (m) | {SHORT[p]} time (s)"
        for p in planners) + " |"
    out = [head, "|" + " --- |" * (2 + 3 * len(planners))]
    for kind in gs.kinds:
        for v in sw.values:
            cells = []
            for p in planners:
                rows = gs.rows(m, kind, sw.name, v, p)
                if not rows:
                    cells += ["-", "-", "-"]
                    continue
                s = C.summarise_rows(rows)[0]
                cells += [C.fmt_ci(s["success"], 0, pct=True), C.fmt_ci(s["min_clearance"]),
                          C.fmt_ci(s["travel_time"], 1)]
            out.append(f"| {kind} | {sw.label(v, res0)} | " + " | ".join(cells) + " |")
    return out


def crossing_table(gs: GeneratedStudy, m: Matrix, sw: Sweep) -> list[str]:
    """Collision and success rates (Wilson) and clearance (t, successful runs) per
    planner and value."""
    out = [f"| planner | {sw.name} | runs | collisions | success | min clearance (m) |",
           "| --- | --- | --- | --- | --- | --- |"]
    for kind in gs.kinds:
        for p in gs.base_planners:
            for v in sw.values:
                rows = gs.rows(m, kind, sw.name, v, p)
                if not rows:
                    continue
                s = C.summarise_rows(rows)[0]
                out.append(f"| {p} | {v} | {s['runs']} | "
                           f"{C.fmt_ci(s['collisions'], 0, pct=True)} | "
                           f"{C.fmt_ci(s['success'], 0, pct=True)} | "
                           f"{C.fmt_ci(s['min_clearance'])} |")
    return out


def mean_clearance(rows: Sequence[dict[str, Any]]) -> float | None:
    """Mean clearance over the successful runs (the one rule)."""
    ci = C.mean_ci([c for r in rows if (c := V.clearance(r)) is not None])
    return None if ci is None else ci[0]


def gamma_match(target: float | None, gammas: Sequence[float], apf: Sequence[float | None]
                ) -> str:
    """The sentence for the gamma at which APF's clearance equals `target`."""
    if target is None or all(a is None for a in apf):
        return "not measured"
    g = V.interpolate_to(gammas, apf, target)
    vals = ", ".join(f"{x:g}: {f(a)} m" for x, a in zip(gammas, apf, strict=True))
    if g is not None:
        return (f"gamma ~ {g:.3g} (linear interpolation; APF clearance at gamma {vals}; "
                f"target {target:.2f} m)")
    known = [a for a in apf if a is not None]
    side = "above" if min(known) > target else "below" if max(known) < target else "around"
    return (f"no crossing within gamma {gammas[0]:g}..{gammas[-1]:g}: APF stays {side} "
            f"{target:.2f} m (APF clearance at gamma {vals})")


def d_clip_of(row: dict[str, Any] | None) -> dict[str, float] | None:
    st = (row or {}).get("planner_stats") or {}
    return st.get("d_clip") if isinstance(st, dict) else None


def d_clip_table(items: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """(label, row) pairs: the band the run actually used, from its field rebuilds."""
    out = ["| run | field rebuilds | d_clip first (m) | d_clip last (m) | min (m) | max (m) |",
           "| --- | --- | --- | --- | --- | --- |"]
    n = 0
    for label, r in items:
        d = d_clip_of(r)
        if d is None:
            continue
        n += 1
        out.append(f"| {label} | {r['planner_stats'].get('field_rebuilds', '-')} | "
                   f"{f(d['first'])} | {f(d['last'])} | {f(d['min'])} | {f(d['max'])} |")
    return out if n else []


def d_clip_range(rows: Sequence[dict[str, Any]]) -> str:
    ds = [d for d in (d_clip_of(r) for r in rows) if d is not None]
    if not ds:
        return "-"
    lo, hi = min(d["min"] for d in ds), max(d["max"] for d in ds)
    return f"{lo:.2f}-{hi:.2f} m" if hi - lo >= 0.005 else f"{lo:.2f} m"


def robustness_table(items: Sequence[tuple[str, str, tuple[float, float],
                                            dict[str, Any] | None]]) -> list[str]:
    """(scenario, planner, (mass, damping), row) in display order."""
    out = ["| scenario | planner | mass x | damping x | status | collided | "
           "min clearance (m) | travel time (s) |", "|" + " --- |" * 8]
    for sc, p, (mass, damp), r in items:
        if r is None:
            continue
        out.append(f"| {sc} | {p} | {mass:g} | {damp:g} | {r['status']} | "
                   f"{'yes' if r['collided'] else 'no'} | {f(r['min_clearance'])} | "
                   f"{f(r['travel_time'], 1)} |")
    return out


def fit_offset(gammas: Sequence[float], clearances: Sequence[float | None]
               ) -> tuple[float, float, float] | None:
    """Least squares clearance = c0 + c1 / gamma: (c0, c1, rms residual)."""
    import numpy as np

    pts = [(1.0 / g, c) for g, c in zip(gammas, clearances, strict=True) if c is not None]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    A = np.vstack([np.ones_like(x), x]).T
    (c0, c1), *_ = np.linalg.lstsq(A, y, rcond=None)
    rms = float(np.sqrt(np.mean((A @ np.array([c0, c1]) - y) ** 2)))
    return float(c0), float(c1), rms


def stopped_early(rows: dict[tuple, dict[str, Any]], limit_s: float, stall_s: float
                  ) -> list[str]:
    """Sentences listing the runs stopped by the wall-clock limit (a loaded machine, not
    the planner) and those stopped by the progress bound (`stalled`), which count as
    unsuccessful (the one rule); empty when there are none."""
    out = []
    wt = [k for k, r in rows.items() if r.get("status") == "wall-timeout"]
    if wt:
        out += [f"{len(wt)} of {len(rows)} runs stopped at the {limit_s:g} s wall-clock "
                "limit (status `wall-timeout`; unsuccessful, by the one rule): "
                + "; ".join(f"{k[0]} {k[1]} {k[2]}" for k in wt) + ".", ""]
    st = [k for k, r in rows.items() if r.get("status") == "stalled"]
    if st:
        by: dict[str, int] = {}
        for k in st:
            where = k[0].split("/")[0]
            by[f"{where} {k[1]}"] = by.get(f"{where} {k[1]}", 0) + 1
        out += [f"{len(st)} of {len(rows)} runs stalled (status `stalled`: T_C at the pose "
                f"did not fall by 1 s in {stall_s:g} s of simulated time, docs/results.md; "
                "unsuccessful, by the one rule): "
                + "; ".join(f"{w} {n}" for w, n in sorted(by.items())) + ".", ""]
    return out


def study_cost(rows: dict[tuple, dict[str, Any]], cpu_s: float | None, workers: int = 1
               ) -> str:
    """The sentence on what the study cost: CPU (load does not inflate it much), that
    CPU spread over the workers, and the runs' summed wall time."""
    wall = sum(r.get("wall_time_s") or 0.0 for r in rows.values())
    head = (f"Total CPU {cpu_s / 60:.1f} min (this process and its workers, user + "
            f"system; {cpu_s / 60 / max(workers, 1):.1f} min each over {workers} "
            f"worker(s)); " if cpu_s is not None else "")
    return head + f"the runs' own wall times sum to {wall / 60:.1f} min."


def cost_table(rows: dict[tuple, dict[str, Any]]) -> list[str]:
    """Per planner: runs, simulated time, summed wall time and their ratio (the
    real-time factor on this machine at its load), and the runs not reached."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in rows.values():
        by.setdefault(r["planner"], []).append(r)
    out = ["| planner | runs | simulated (s) | wall (s) | real-time factor | not reached "
           "| of which stalled |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for p, rs in sorted(by.items()):
        sim = sum(r.get("travel_time") or 0.0 for r in rs)
        wall = sum(r.get("wall_time_s") or 0.0 for r in rs)
        out.append(f"| {p} | {len(rs)} | {sim:.0f} | {wall:.0f} | "
                   f"{f(sim / wall, 0) if wall else '-'} | "
                   f"{sum(not r.get('reached') for r in rs)} | "
                   f"{sum(r.get('status') == 'stalled' for r in rs)} |")
    return out
