"""The report's investigations on the bundled scenarios: the gamma sweep's offset
against the paper (MPC-FMCBF's clearance fitted as c0 + c1 / gamma under several
switches), the moving-obstacle travel time, the two orderings that are not pairwise
clearances (clearance falls with gamma; the coastal path within 10 % of A*'s) and the
robustness table (`simulation.model_error`). Every sentence is computed from the runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from planner.contract.scenario import ScenarioError, dumps_scenario
from planner.studies import report as R
from planner.studies import verdict as V
from planner.studies.sensitivity import Matrix, ScenarioStudy, with_fields, with_resolution

GAMMA_FIT = (0.035, 0.07, 0.15, 0.35)
PAPER_GAMMAS = (0.035, 0.15, 0.35)
FIT_VARIANTS = (  # (label, parameter, value, planner params, map resolution)
    ("defaults", "", None, {}, None),
    ("resolution 0.25 m", "resolution", 0.25, {}, 0.25),
    ("resolution 1 m", "resolution", 1.0, {}, 1.0),
    ("dt 0.2 s", "dt", 0.2, {"dt": 0.2}, None),
    ("d_clip fixed 10 m", "d_clip", 10.0, {"d_clip": 10.0}, None),
)
DEFAULT_OF = {"resolution": 0.5, "dt": 0.1, "d_clip": "alpha_clip max(d)"}
MODEL_ERROR = ((0.7, 0.7), (1.0, 1.0), (1.3, 1.3))  # (mass, damping) factors of the plant
ROBUST_PLANNERS = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc")
U_MAX = 2.0


def model_error_supported(study: ScenarioStudy) -> bool:
    try:
        with_fields(study.scenario, simulation={"model_error": {"mass": 0.7, "damping": 1.0}})
    except (ScenarioError, ValueError):
        return False
    return True


@dataclass
class Investigation:
    studies: dict[str, ScenarioStudy]
    fit: dict[tuple[str, str, float], tuple] = field(default_factory=dict)
    robust: dict[tuple[str, str, tuple[float, float]], tuple] = field(default_factory=dict)
    robust_ok: bool = False
    gamma_rows: list[dict[str, Any]] = field(default_factory=list)

    def build(self, m: Matrix) -> None:
        nw = self.studies["narrow-waterway"]
        worlds: dict[float, str] = {}
        for label, _, _, params, res in FIT_VARIANTS:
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
        return V.Point(value, d, d, d, 1)

    def extra_orderings(self, m: Matrix) -> list[tuple[str, str, str]]:
        out = []
        base = self._falls(m, "defaults", "default")
        vs = []
        for param in ("resolution", "dt", "d_clip"):
            pts = []
            for label, par, val, _, _ in FIT_VARIANTS:
                if par == param:
                    pts.append(self._falls(m, label, val))
            dflt = self._falls(m, "defaults", DEFAULT_OF[param])
            if param == "d_clip":
                pts = [dflt, *pts]
            else:
                pts = sorted([*pts, dflt], key=lambda p: p.value)
            vs.append(V.verdict(param, pts, {"dt": " s"}.get(param, " m")))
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
    def sections(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        return self._gamma(m, paper) + self._moving(m, paper) + self._robustness(m)

    def _gamma(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        pg = paper["gamma"]
        L = ["## Narrow waterway: clearance against gamma, and the paper's offset", "",
             "MPC-FMCBF's minimum clearance at each gamma under one switch at a time, "
             "fitted by least squares as c0 + c1 / gamma (the paper's three points fit "
             "the same form).", "",
             "| variant | " + " | ".join(f"gamma {g:g}" for g in GAMMA_FIT)
             + " | c0 (m) | c1 (m) | rms (m) |", "|" + " --- |" * (len(GAMMA_FIT) + 4)]
        fits = {}
        rows_for_plot = []
        for label, *_ in FIT_VARIANTS:
            cs = [V.clearance(self._fit_row(m, label, "mpc-fmcbf", g)) for g in GAMMA_FIT]
            fits[label] = R.fit_offset(GAMMA_FIT, cs)
            L.append(self._fit_line(label, cs, fits[label]))
        cs = [V.clearance(self._fit_row(m, "defaults", "mpc-apfcbf", g)) for g in GAMMA_FIT]
        L.append(self._fit_line("MPC-APFCBF, defaults", cs, R.fit_offset(GAMMA_FIT, cs)))
        pf = R.fit_offset(list(pg), list(pg.values()))
        L.append("| paper (MPC-FMCBF) | " + " | ".join(R.f(pg.get(g)) for g in GAMMA_FIT)
                 + f" | {pf[0]:.3f} | {pf[1]:.4f} | {pf[2]:.3f} |")
        for g in GAMMA_FIT:
            r = self._fit_row(m, "defaults", "mpc-fmcbf", g)
            if r is not None:
                rows_for_plot.append({**r, "gamma": g})
        self.gamma_rows = rows_for_plot
        ok = {k: v for k, v in fits.items() if v is not None}
        L.append("")
        if ok and "defaults" in ok:
            d = ok["defaults"]
            best = min(ok, key=lambda k: abs(ok[k][0] - pf[0]))
            L.append(f"Measured: at the defaults c0 = {d[0]:.3f} m and c1 = {d[1]:.4f} m "
                     f"against the paper's c0 = {pf[0]:.3f} m and c1 = {pf[1]:.4f} m (the "
                     f"1/gamma terms differ by a factor {d[1] / pf[1]:.2f}). The variant "
                     f"whose offset is closest to the paper's is '{best}' (c0 = "
                     f"{ok[best][0]:.3f} m). "
                     + ("It closes the offset to within 0.05 m."
                        if abs(ok[best][0] - pf[0]) <= 0.05 else
                        "No variant tried closes the offset to within 0.05 m: the offset "
                        "is still open; it is not explained by the grid resolution, the "
                        "MPC step or the barrier band over the ranges above."))
            L.append("")
        return L

    @staticmethod
    def _fit_line(label: str, cs: list, fit) -> str:
        tail = " - | - | - |" if fit is None else f" {fit[0]:.3f} | {fit[1]:.4f} | {fit[2]:.3f} |"
        return f"| {label} | " + " | ".join(R.f(c) for c in cs) + " |" + tail

    def _moving(self, m: Matrix, paper: dict[str, Any]) -> list[str]:
        st = self.studies["moving-obstacles"]
        sc = st.scenario
        straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y) - sc.goal.tolerance
        p_time = paper["moving-obstacles"]["mpc-fmcbf"][0]
        L = ["## Moving obstacles: travel time against the paper's", "",
             "Every run of the moving-obstacle study (one switch at a time from the "
             "defaults); mean speed = path length / travel time.", "",
             "| variant | planner | status | travel time (s) | length (m) | mean speed (m/s) "
             "| min clearance (m) | d_clip first -> last (m) |", "|" + " --- |" * 8]
        seen, times = set(), []
        for (sweep, v, p), k in st.keys.items():
            if k in seen:
                continue
            seen.add(k)
            r = m[k]
            label = "defaults" if sweep == "base" else f"{sweep} = {v}"
            speed = r["path_length"] / r["travel_time"] if r["travel_time"] else None
            d = R.d_clip_of(r)
            dc = "-" if d is None else f"{d['first']:.1f} -> {d['last']:.1f}"
            L.append(f"| {label} | {p} | {r['status']} | {R.f(r['travel_time'], 1)} | "
                     f"{R.f(r['path_length'], 1)} | {R.f(speed)} | {R.f(r['min_clearance'])} "
                     f"| {dc} |")
            if p == "mpc-fmcbf" and r["reached"]:
                times.append((abs(r["travel_time"] - p_time), label, r))
        L.append("")
        base = st.row(m, "base", None, "mpc-fmcbf")
        if base is not None and times:
            lo = min(t[2]["travel_time"] for t in times)
            hi = max(t[2]["travel_time"] for t in times)
            gap, label, best = min(times, key=lambda t: t[0])
            need = base["path_length"] / p_time
            v0 = base["path_length"] / base["travel_time"]
            L.append(
                f"Measured: the straight line from start to the goal circle is {straight:.1f} m, "
                f"so at u_max = {U_MAX:g} m/s no run arrives before {straight / U_MAX:.1f} s. "
                f"MPC-FMCBF's travel time over the {len(times)} runs that reached spans "
                f"{lo:.1f}-{hi:.1f} s. Over our default route ({base['path_length']:.1f} m) the "
                f"paper's {p_time:g} s would mean a mean speed of {need:.2f} m/s, "
                f"{100 * need / U_MAX:.0f} % of u_max, against our {v0:.2f} m/s. "
                f"Closest to the paper: '{label}' at {best['travel_time']:.1f} s. "
                + ("That is within 10 % of the paper's time."
                   if gap <= 0.1 * p_time else
                   "No switch tried comes within 10 % of the paper's time: still open. At "
                   f"our mean speed a {p_time:g} s arrival needs a route of about "
                   f"{v0 * p_time:.0f} m."))
            L.append("")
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
