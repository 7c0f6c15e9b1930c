"""The report's investigations of the paper's open figures on the bundled scenarios, each
ending "explained by X", "partly explained by X" or "open", decided by the numbers
(`judge`):

- the gamma offset: MPC-FMCBF's clearance in the narrow waterway at each gamma under one
  switch at a time (the grid, the MPC step, the band, T_C inside obstacles continued or
  masked), fitted as c0 + c1 / gamma beside the paper's three points;
- the MPC step: the dt and the speeds the paper's Table 1 implies, from its rows, and
  the paper's MPC-FMCBF figures at each swept dt;
- the moving-obstacle travel time: a sweep of the thrust cap (`vehicle.thrust_max`)
  reporting time and clearance of both planners;

and the two orderings that are not pairwise clearances (clearance falls with gamma; the
coastal path within 10 % of A*'s) and the robustness table (`simulation.model_error`).
Every sentence is computed from the runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.contract.scenario import ScenarioError, dumps_scenario
from planner.studies import report as R
from planner.studies import verdict as V
from planner.studies.sensitivity import (
    Matrix,
    ScenarioStudy,
    path_supported,
    planner_defaults,
    supports,
    with_fields,
    with_path,
    with_resolution,
)

GAMMA_FIT = (0.035, 0.07, 0.15, 0.35)
PAPER_GAMMAS = (0.035, 0.15, 0.35)
FIT_VARIANTS = (  # (label, parameter, value, planner params, map resolution)
    ("defaults", "", None, {}, None),
    ("resolution 0.25 m", "resolution", 0.25, {}, 0.25),
    ("resolution 1 m", "resolution", 1.0, {}, 1.0),
    ("dt 0.15 s", "dt", 0.15, {"dt": 0.15}, None),
    ("dt 0.2 s", "dt", 0.2, {"dt": 0.2}, None),
    ("d_clip fixed 10 m", "d_clip", 10.0, {"d_clip": 10.0}, None),
    ("T_C masked", "tc_inside", "masked", {"tc_inside": "masked"}, None),
    ("T_C masked, resolution 0.25 m", "tc_inside", "masked 0.25 m",
     {"tc_inside": "masked"}, 0.25),
)
DEFAULT_OF = {"resolution": 0.5, "dt": 0.1, "d_clip": "alpha_clip max(d)",
              "tc_inside": "continued"}
MODEL_ERROR = ((0.7, 0.7), (1.0, 1.0), (1.3, 1.3))  # (mass, damping) factors of the plant
ROBUST_PLANNERS = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc")
THRUST_CAPS = (30.0, 20.0, 15.0, 12.0)  # N, below the plant's own cap
THRUST_PLANNERS = ("mpc-fmcbf", "mpc-apfcbf")
TOLERANCE = 0.10
"""A paper figure is matched when ours is within 10 % of it or within the solver noise
(the practical margin), whichever is larger."""
TABLE1 = ((36.9098, 11.8954), (37.0373, 12.0291), (37.1863, 12.1949), (37.3363, 12.3812),
          (37.4765, 12.5771))
"""The predicted positions (x, y) of the paper's Table 1, in metres."""


def model_error_supported(study: ScenarioStudy) -> bool:
    try:
        with_fields(study.scenario, simulation={"model_error": {"mass": 0.7, "damping": 1.0}})
    except (ScenarioError, ValueError):
        return False
    return True


def default_thrust() -> float:
    from planner.vehicle.dynamics import Dynamics

    return Dynamics().fx_max


@dataclass(frozen=True)
class Figure:
    """One of the paper's figures against ours: at the defaults and under a variant."""

    name: str
    paper: float
    default: float | None
    variant: float | None
    tol: float  # absolute tolerance, m or s

    def matched(self, v: float | None) -> bool:
        return v is not None and abs(v - self.paper) <= self.tol

    @property
    def halved(self) -> bool:
        """The variant at least halves the default's gap to the paper."""
        if self.default is None or self.variant is None:
            return False
        return abs(self.variant - self.paper) <= 0.5 * abs(self.default - self.paper)


def tolerance(paper: float, margin: float) -> float:
    return max(TOLERANCE * abs(paper), margin)


def judge(figures: Sequence[Figure]) -> str:
    """'reproduced' (every figure matched at the defaults already), 'explained' (every
    figure matched under the variant), 'partly' (one matched that the defaults miss, or
    one gap at least halved) or 'open'."""
    if figures and all(f.matched(f.default) for f in figures):
        return "reproduced"
    if figures and all(f.matched(f.variant) for f in figures):
        return "explained"
    if any(f.matched(f.variant) and not f.matched(f.default) for f in figures) or \
            any(f.halved for f in figures):
        return "partly"
    return "open"


def best_variant(candidates: dict[str, list[Figure]]) -> tuple[str | None, str]:
    """The variant that explains most (explained > partly > open), ties broken by the
    smallest sum of relative gaps; (None, 'open') without candidates."""
    rank = {"reproduced": 0, "explained": 0, "partly": 1, "open": 2}
    best, state, score = None, "open", None
    for label, figs in candidates.items():
        s = judge(figs)
        gap = sum(abs((f.variant if f.variant is not None else math.inf) - f.paper)
                  / max(abs(f.paper), 1e-9) for f in figs)
        key = (rank[s], gap)
        if score is None or key < score:
            best, state, score = label, s, key
    return best, state


def ending(label: str | None, state: str, what: str) -> str:
    if state == "reproduced":
        return f"{what}: reproduced at the defaults."
    if state == "explained":
        return f"{what}: explained by {label}."
    if state == "partly":
        return f"{what}: partly explained by {label}."
    return f"{what}: open (no variant tried matches a figure or halves a gap)."


def figures_line(figs: Sequence[Figure], unit: dict[str, str]) -> str:
    return "; ".join(f"{f.name} {R.f(f.variant)}{unit.get(f.name, '')} (paper {f.paper:g}, "
                     f"defaults {R.f(f.default)})" for f in figs)


def table1() -> dict[str, Any]:
    """Step lengths and heading changes of Table 1's predicted positions, and the dt
    they imply at the MPC's u_max and r_max (read from its defaults)."""
    d = planner_defaults("mpc-fmcbf")
    steps = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(TABLE1, TABLE1[1:],
                                                                   strict=False)]
    heads = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(TABLE1, TABLE1[1:],
                                                                   strict=False)]
    turns = [abs(b - a) for a, b in zip(heads, heads[1:], strict=False)]
    dt = d["dt"]
    return {"steps": steps, "turns": turns, "dt": dt, "u_max": d["u_max"],
            "r_max": d["r_max"], "u_at_dt": max(steps) / dt, "r_at_dt": max(turns) / dt,
            "dt_for_u": max(steps) / d["u_max"], "dt_for_r": max(turns) / d["r_max"]}


@dataclass
class Investigation:
    studies: dict[str, ScenarioStudy]
    margin_m: float = 0.0  # practical margins (solver noise), for tolerances and ties
    margin_s: float = 0.0
    fit: dict[tuple[str, str, float], tuple] = field(default_factory=dict)
    robust: dict[tuple[str, str, tuple[float, float]], tuple] = field(default_factory=dict)
    thrust: dict[tuple[str, float], tuple] = field(default_factory=dict)
    robust_ok: bool = False
    thrust_ok: bool = False
    variants: list[tuple] = field(default_factory=list)
    gamma_rows: list[dict[str, Any]] = field(default_factory=list)

    def build(self, m: Matrix) -> None:
        nw = self.studies["narrow-waterway"]
        worlds: dict[float, str] = {}
        self.variants = [v for v in FIT_VARIANTS
                         if all(supports("mpc-fmcbf", k) for k in v[3])]
        for label, _, _, params, res in self.variants:
            res = res or nw.scenario.map.resolution
            if res not in worlds:
                worlds[res] = dumps_scenario(with_resolution(nw.scenario, res))
            for g in GAMMA_FIT:
                p = {**params, **({} if g == 0.035 else {"gamma": g})}
                self.fit[(label, "mpc-fmcbf", g)] = m.add(
                    f"narrow-waterway/{res}", worlds[res], "mpc-fmcbf", p,
                    {"scenario_key": "narrow-waterway"})
        res0 = nw.scenario.map.resolution
        for g in GAMMA_FIT:
            self.fit[("defaults", "mpc-apfcbf", g)] = m.add(
                f"narrow-waterway/{res0}", worlds[res0], "mpc-apfcbf",
                {} if g == 0.035 else {"gamma": g}, {"scenario_key": "narrow-waterway"})
        mo = self.studies["moving-obstacles"]
        self.thrust_ok = path_supported(mo.scenario, "vehicle.thrust_max", THRUST_CAPS[0])
        if self.thrust_ok:
            for cap in THRUST_CAPS:
                text = dumps_scenario(with_path(mo.scenario, "vehicle.thrust_max", cap))
                for p in THRUST_PLANNERS:
                    self.thrust[(p, cap)] = m.add(
                        f"moving-obstacles/{res0}/thrust{cap:g}", text, p, {},
                        {"scenario_key": "moving-obstacles"})
        self.robust_ok = model_error_supported(nw)
        if not self.robust_ok:
            return
        for name, st in self.studies.items():
            for me in MODEL_ERROR:
                text = dumps_scenario(with_fields(st.scenario, simulation={
                    "model_error": {"mass": me[0], "damping": me[1]}})) if me != (1.0, 1.0) \
                    else dumps_scenario(st.scenario)
                tag = f"{name}/{st.scenario.map.resolution}" + ("" if me == (1.0, 1.0)
                                                                else f"/me{me}")
                for p in ROBUST_PLANNERS:
                    if p in st.planners:
                        self.robust[(name, p, me)] = m.add(tag, text, p, {},
                                                           {"scenario_key": name})

    # -- orderings that are not a pair of clearances ---------------------------------------
    def _fit_row(self, m: Matrix, label: str, planner: str, g: float) -> dict[str, Any] | None:
        k = self.fit.get((label, planner, g))
        return None if k is None else m[k]

    def _falls(self, m: Matrix, label: str, value: Any) -> V.Point:
        c = [V.clearance(self._fit_row(m, label, "mpc-fmcbf", g)) for g in PAPER_GAMMAS]
        if any(x is None for x in c):
            return V.Point(value, None, None, None, 0)
        d = min(a - b for a, b in zip(c, c[1:], strict=False))
        return V.Point(value, d, d, d, 1, self.margin_m)

    def extra_orderings(self, m: Matrix) -> list[tuple[str, str, str]]:
        out = []
        base = self._falls(m, "defaults", "default")
        vs = []
        for param in dict.fromkeys(v[1] for v in self.variants if v[1]):
            pts = [self._falls(m, label, val) for label, par, val, _, _ in self.variants
                   if par == param]
            dflt = self._falls(m, "defaults", DEFAULT_OF[param])
            if all(isinstance(p.value, float | int) for p in [*pts, dflt]):
                pts = sorted([*pts, dflt], key=lambda p: p.value)
            else:
                pts = [dflt, *pts]
            vs.append(V.verdict(param, pts, {"dt": " s", "tc_inside": ""}.get(param, " m")))
        out.append(("narrow-waterway: FMCBF clearance falls as gamma rises "
                    "(0.035 > 0.15 > 0.35; smallest step, m)", "0.48 > 0.29 > 0.20",
                    f"{V.fmt_point(base)}: {V.overall(base, vs)}"))
        st = self.studies.get("coastal")
        if st is not None:
            def ratio(sweep: str, v: Any, value: Any) -> V.Point:
                a, f = st.row(m, sweep, v, "astar"), st.row(m, sweep, v, "mpc-fmcbf")
                if a is None or f is None or not (f["reached"] and a["reached"]):
                    return V.Point(value, None, None, None, 0)
                d = 1.10 * a["path_length"] - f["path_length"]
                return V.Point(value, d, d, d, 1)

            b = ratio("base", None, "default")
            vs = [V.verdict(sw.name, [ratio(sw.name, v, sw.resolve(v, st.scenario.map.resolution))
                                      for v in sw.values], sw.unit)
                  for sw in st.sweeps if sw.name in ("gamma", "dt", "resolution")]
            out.append(("coastal: FMCBF path at most 10 % longer than A* (margin, m)",
                        "195.2 <= 1.1 x 191.1", f"{V.fmt_point(b)}: {V.overall(b, vs)}"))
        return out

    # -- sections ----------------------------------------------------------------------
    def sections(self, m: Matrix, paper: dict[str, Any], gamma_figure=None) -> list[str]:
        """The sections in order; `gamma_figure(rows)` (optional) draws the gamma sweep
        and returns the lines that show it, placed after the gamma section."""
        L = self._gamma(m, paper)
        if gamma_figure is not None and self.gamma_rows:
            L += gamma_figure(self.gamma_rows)
        return L + self._step(m, paper) + self._moving(m, paper) + self._robustness(m)

    def _gamma(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        pg = paper["gamma"]
        pf = R.fit_offset(list(pg), list(pg.values()))
        L = ["## Narrow waterway: clearance against gamma, and the paper's offset", "",
             "MPC-FMCBF's minimum clearance at each gamma under one switch at a time, "
             "fitted by least squares as c0 + c1 / gamma; the same fit of the paper's three "
             f"points leaves an rms residual of {pf[2]:.3f} m. `T_C masked` "
             "(`tc_inside=masked`) gives T_C inside the known obstacles the unreachable "
             "value instead of continuing it from the water.", "",
             "| variant | " + " | ".join(f"gamma {g:g}" for g in GAMMA_FIT)
             + " | c0 (m) | c1 (m) | rms (m) |", "|" + " --- |" * (len(GAMMA_FIT) + 4)]
        fits, cands = {}, {}
        base = [V.clearance(self._fit_row(m, "defaults", "mpc-fmcbf", g)) for g in PAPER_GAMMAS]
        for label, *_ in self.variants:
            cs = [V.clearance(self._fit_row(m, label, "mpc-fmcbf", g)) for g in GAMMA_FIT]
            fits[label] = R.fit_offset(GAMMA_FIT, cs)
            L.append(self._fit_line(label, cs, fits[label]))
            if label != "defaults":
                cands[label] = [
                    Figure(f"gamma {g:g}", pg[g], b, V.clearance(
                        self._fit_row(m, label, "mpc-fmcbf", g)),
                        tolerance(pg[g], self.margin_m))
                    for g, b in zip(PAPER_GAMMAS, base, strict=True)]
        cs = [V.clearance(self._fit_row(m, "defaults", "mpc-apfcbf", g)) for g in GAMMA_FIT]
        L.append(self._fit_line("MPC-APFCBF, defaults", cs, R.fit_offset(GAMMA_FIT, cs)))
        L.append("| paper (MPC-FMCBF) | " + " | ".join(R.f(pg.get(g)) for g in GAMMA_FIT)
                 + f" | {pf[0]:.3f} | {pf[1]:.4f} | {pf[2]:.3f} |")
        self.gamma_rows = [{**r, "gamma": g} for g in GAMMA_FIT
                           if (r := self._fit_row(m, "defaults", "mpc-fmcbf", g)) is not None]
        L.append("")
        d = fits.get("defaults")
        if d is not None and cands:
            label, state = best_variant(cands)
            fl = fits.get(label)
            L.append(
                f"Measured: at the defaults c0 = {d[0]:.3f} m and c1 = {d[1]:.4f} m against "
                f"the paper's c0 = {pf[0]:.3f} m and c1 = {pf[1]:.4f} m. A figure is matched "
                f"within max({100 * TOLERANCE:.0f} %, {self.margin_m:g} m). Closest: "
                f"'{label}' (" + figures_line(cands[label], {}) + ")"
                + (f", c0 = {fl[0]:.3f} m, c1 = {fl[1]:.4f} m" if fl else "") + ". "
                + ending(label, state, "The gamma offset"))
            L.append("")
        return L

    @staticmethod
    def _fit_line(label: str, cs: list, fit) -> str:
        tail = " - | - | - |" if fit is None else f" {fit[0]:.3f} | {fit[1]:.4f} | {fit[2]:.3f} |"
        return f"| {label} | " + " | ".join(R.f(c) for c in cs) + " |" + tail

    def _paper_fmcbf(self, m: Matrix, paper: dict[str, Any], sweep: str, v: Any
                     ) -> tuple[list[tuple[str, float, float | None, float]], float | None]:
        """(name, paper, ours, tolerance) of the paper's MPC-FMCBF clearances on the three
        scenarios under (sweep, v), and the coastal path length."""
        out = []
        for where, pv in (("coastal", paper["coastal"]["mpc-fmcbf"][1]),
                          ("narrow-waterway", paper["narrow-waterway"]["mpc-fmcbf"]),
                          ("moving-obstacles", paper["moving-obstacles"]["mpc-fmcbf"][1])):
            st = self.studies.get(where)
            r = None if st is None else st.row(m, sweep, v, "mpc-fmcbf")
            out.append((f"{where} clearance", pv, _ok(r, "min_clearance"),
                        tolerance(pv, self.margin_m)))
        st = self.studies.get("coastal")
        return out, _ok(None if st is None else st.row(m, sweep, v, "mpc-fmcbf"),
                        "path_length")

    def _step(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        t = table1()
        L = ["## The MPC step: what the paper's Table 1 implies", "",
             "Table 1's predicted positions are "
             + ", ".join(f"{s:.3f}" for s in t["steps"]) + " m apart, with heading changes "
             "of " + ", ".join(f"{x:.3f}" for x in t["turns"]) + " rad between steps. At "
             f"our dt = {t['dt']:g} s that is u up to {t['u_at_dt']:.2f} m/s and r up to "
             f"{t['r_at_dt']:.2f} rad/s, against the limits u_max = {t['u_max']:g} m/s and "
             f"r_max = {t['r_max']:g} rad/s: the table needs dt >= {t['dt_for_u']:.3f} s "
             f"for u and dt >= {t['dt_for_r']:.3f} s for r (the paper's text gives "
             "0.01 s).", ""]
        st = self.studies.get("coastal")
        dts = next((sw for sw in st.sweeps if sw.name == "dt"), None) if st else None
        if dts is None:
            return L + ["Not run: the studies have no dt sweep.", ""]
        base, length = self._paper_fmcbf(m, paper, "base", None)
        L += ["The paper's MPC-FMCBF clearances (m) and coastal path length at each dt (one "
              "run each from the scenario's start):", "",
              "| dt (s) | " + " | ".join(n for n, *_ in base) + " | coastal length (m) |",
              "|" + " --- |" * (len(base) + 2),
              f"| {t['dt']:g} (default) | " + " | ".join(R.f(v) for _, _, v, _ in base)
              + f" | {R.f(length, 1)} |"]
        cands = {}
        for v in dts.values:
            if v == t["dt"]:
                continue
            figs, length = self._paper_fmcbf(m, paper, "dt", v)
            L.append(f"| {v:g} | " + " | ".join(R.f(x) for _, _, x, _ in figs)
                     + f" | {R.f(length, 1)} |")
            cands[f"dt = {v:g} s"] = [Figure(n, p, b[2], x, tol) for (n, p, x, tol), b
                                      in zip(figs, base, strict=True)]
        L.append("| paper | " + " | ".join(f"{p:g}" for _, p, _, _ in base)
                 + f" | {paper['coastal']['mpc-fmcbf'][0]:g} |")
        label, state = best_variant(cands)
        L += ["", f"Measured: closest '{label}' (" + figures_line(cands[label], {}) + "). "
              + ending(label, state, "The paper's MPC-FMCBF clearances"), ""]
        return L

    def _moving(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        st = self.studies["moving-obstacles"]
        sc = st.scenario
        u_max = planner_defaults("mpc-fmcbf")["u_max"]
        straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y) - sc.goal.tolerance
        pm = paper["moving-obstacles"]
        L = ["## Moving obstacles: travel time against the paper's", "",
             f"The straight line from start to the goal circle is {straight:.1f} m: at "
             f"u_max = {u_max:g} m/s no run arrives before {straight / u_max:.1f} s (the "
             f"paper: MPC-FMCBF {pm['mpc-fmcbf'][0]:g} s, MPC-APFCBF "
             f"{pm['mpc-apfcbf'][0]:g} s).", ""]
        base = {p: st.row(m, "base", None, p) for p in THRUST_PLANNERS}
        if not self.thrust_ok:
            return L + ["The thrust-cap sweep is not run: this build's scenario format has "
                        "no `vehicle.thrust_max`.", ""]
        cap0 = default_thrust()
        L += [f"`vehicle.thrust_max` caps the surge thrust (the plant's own is {cap0:g} N); "
              "the MPC keeps its u_max. Each cap, both planners:", "",
              "| thrust cap (N) | planner | status | travel time (s) | mean speed (m/s) | "
              "min clearance (m) | FMCBF clearance > APF |", "|" + " --- |" * 7]
        cands: dict[str, list[Figure]] = {}
        caps = [(cap0, base)] + [(c, {p: m[self.thrust[(p, c)]] for p in THRUST_PLANNERS})
                                 for c in THRUST_CAPS]
        order: dict[str, list[str]] = {}
        for cap, rows in caps:
            pt = V.single(rows["mpc-fmcbf"], rows["mpc-apfcbf"], cap, self.margin_m)
            order.setdefault(pt.state, []).append(f"{cap:g} N")
            for p in THRUST_PLANNERS:
                r = rows[p]
                speed = r["path_length"] / r["travel_time"] if r["travel_time"] else None
                L.append(f"| {cap:g}{' (plant)' if cap == cap0 else ''} | {p} | {r['status']} "
                         f"| {R.f(r['travel_time'], 1)} | {R.f(speed)} | "
                         f"{R.f(r['min_clearance'])} | {pt.state} |")
            if cap != cap0:
                cands[f"a {cap:g} N thrust cap"] = [
                    Figure(f"{R.SHORT[p]} {what}", pm[p][i], _ok(base[p], metric),
                           _ok(rows[p], metric),
                           tolerance(pm[p][i], self.margin_s if i == 0 else self.margin_m))
                    for p in THRUST_PLANNERS
                    for i, (what, metric) in enumerate((("time", "travel_time"),
                                                        ("clearance", "min_clearance")))]
        label, state = best_variant(cands)
        L += ["", f"Measured: closest {label} (" + figures_line(
            cands[label], {n: " s" for n in ("FMCBF time", "APF time")}) + "). The paper's "
            "ordering FMCBF clearance > APF " + "; ".join(
                f"{st} at {', '.join(cs)}" for st, cs in order.items()) + ". "
            + ending(label, state, "The paper's moving-obstacle times and clearances"), ""]
        return L

    def _robustness(self, m: Matrix) -> list[str]:
        L = ["## Robustness: model error in the plant", ""]
        if not self.robust_ok:
            return L + ["Not run: this build's scenario format has no "
                        "`simulation.model_error`.", ""]
        items = [(name, p, me, m[k]) for (name, p, me), k in self.robust.items()]
        L += ["`simulation.model_error` scales the plant's Table 2 mass and damping terms; "
              "the planner and the tracker keep the nominal model.", "",
              *R.robustness_table(items), ""]
        bad = [(n, p, me) for n, p, me, r in items if r["collided"]]
        L.append(f"Measured: {len(bad)} of {len(items)} runs collided"
                 + (": " + ", ".join(f"{n} {p} mass x{me[0]:g} damping x{me[1]:g}"
                                     for n, p, me in bad) if bad else "") + ".")
        return L + [""]


def _ok(row: dict[str, Any] | None, metric: str) -> float | None:
    """The metric of a successful run (the one rule, stats.successful), None otherwise."""
    from planner.studies.stats import successful

    return row.get(metric) if successful(row) else None
