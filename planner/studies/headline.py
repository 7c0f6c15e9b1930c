"""The report's verdicts (docs/reproduction/report.md, "Verdicts" and "Fronts"): every pair
of planners on every place (a bundled scenario over its jittered starts, a generated
kind over its worlds) compared on success, collisions, clearance and time with Holm's
correction over the whole family (stats.py), and each pair of MPC fronts compared at
equal time and at equal clearance (fronts.py). Every sentence is built from the runs.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.studies import fronts as F
from planner.studies import stats
from planner.studies.report import SHORT
from planner.studies.sensitivity import MPCS, GeneratedStudy, Matrix, ScenarioStudy

ORDER = ("mpc-fmcbf", "mpc-apfcbf", "mpc-dc", "astar", "fmm", "qlearning")


def pairs(planners: Sequence[str]) -> list[tuple[str, str]]:
    """Every pair once, the earlier of ORDER first (MPC-FMCBF is always A)."""
    ps = sorted(planners, key=lambda p: (ORDER.index(p) if p in ORDER else len(ORDER), p))
    return list(itertools.combinations(ps, 2))


@dataclass
class Place:
    name: str
    key: str  # what pairs the runs: "jitter" (a bundled scenario) or "seed"
    planners: Sequence[str]
    rows: Callable[[str], list[dict[str, Any]]]
    what: str  # "20 jittered starts", "50 worlds"


def places(m: Matrix, scenarios: dict[str, ScenarioStudy], gen: GeneratedStudy,
           cross: GeneratedStudy | None) -> list[Place]:
    out = []
    for name, st in scenarios.items():
        if st.jitter:
            out.append(Place(name, "jitter", list(st.planners),
                             lambda p, st=st: st.jittered(m, p),
                             f"{st.jitter} jittered starts"))
    for kind in gen.kinds:
        out.append(Place(kind, "seed", gen.planners,
                         lambda p, k=kind: gen.rows(m, k, "base", None, p),
                         f"{len(gen.seeds)} worlds"))
    if cross is not None:
        for kind in cross.kinds:
            out.append(Place(kind, "seed", list(cross.base_planners),
                             lambda p, k=kind: cross.rows(m, k, "base", None, p),
                             f"{len(cross.seeds)} worlds"))
    return out


def comparisons(pl: Sequence[Place], margins: stats.Margins
                ) -> tuple[list[stats.Comparison], int]:
    comps = [stats.compare(p.name, a, b, p.rows(a), p.rows(b), margins, p.key)
             for p in pl for a, b in pairs(p.planners)]
    return stats.apply_holm(comps)


def _p(c: stats.Criterion) -> str:
    return "-" if c.p_adj is None else f"p {c.p_adj:.2g}"


def _rate(c: stats.Criterion) -> str:
    if c.rates is None:
        return "-"
    a, b = c.rates
    return f"{100 * a:.0f} / {100 * b:.0f} % ({c.counts[0]} : {c.counts[1]}, {_p(c)})"


def _diff(c: stats.Criterion, d: int) -> str:
    if c.effect is None:
        return "-"
    return (f"{c.effect:+.{d}f} [{c.lo:+.{d}f}, {c.hi:+.{d}f}] (n {c.n}, {_p(c)})")


def clearance_alone(c: stats.Criterion) -> str:
    """The clearance-only view: the paired clearance interval above 0 (holds), below
    (fails) or across (tie), without margin or correction."""
    if c.effect is None:
        return "n/a"
    if c.lo > 0:
        return "A more"
    if c.hi < 0:
        return "B more"
    return "tie"


def verdict_table(comps: Sequence[stats.Comparison], pl: Sequence[Place]) -> list[str]:
    what = {p.name: p.what for p in pl}
    out = ["| where | A vs B | success A / B (A only : B only, Holm p) | collisions A / B | "
           "clearance A - B (m) | time A - B (s) | verdict | clearance alone |",
           "|" + " --- |" * 8]
    for c in comps:
        cr = c.criteria
        out.append(f"| {c.where} ({what.get(c.where, c.n)}) | {SHORT[c.a]} vs {SHORT[c.b]} | "
                   f"{_rate(cr['success'])} | {_rate(cr['collisions'])} | "
                   f"{_diff(cr['clearance'], 2)} | {_diff(cr['time'], 1)} | "
                   f"{c.verdict(names=SHORT)} | {clearance_alone(cr['clearance'])} |")
    return out


def verdict_counts(comps: Sequence[stats.Comparison], a: str = "mpc-fmcbf") -> str:
    """How the pairs with `a` came out, per opponent, as one sentence."""
    parts = []
    for b in ORDER:
        cs = [c for c in comps if c.a == a and c.b == b]
        if not cs:
            continue
        by: dict[str, list[str]] = {}
        for c in cs:
            st = c.state()
            word = {"a": f"{SHORT[a]} dominates", "b": f"{SHORT[b]} dominates",
                    "trade-off": "trade-off", "none": "no difference"}[st]
            by.setdefault(word, []).append(c.where)
        parts.append(f"against {SHORT[b]}: " + "; ".join(
            f"{w} on {', '.join(ws)}" for w, ws in by.items()))
    return f"{SHORT[a]} " + " | ".join(parts) + "." if parts else ""


# -- fronts --------------------------------------------------------------------------
@dataclass
class Fronts:
    """The knob sweeps behind the fronts: on the generated worlds (the same worlds as
    the verdicts) and on the bundled scenarios in `scenarios` (one run per setting)."""

    gen: GeneratedStudy
    scenarios: dict[str, ScenarioStudy]

    @classmethod
    def build(cls, m: Matrix, gen: GeneratedStudy, bundled: dict[str, Any],
              sweeps: Sequence[F.Sweep]) -> Fronts:
        fg = GeneratedStudy(gen.kinds, gen.seeds, sweeps, MPCS, dict(gen.gen_options),
                            worlds=gen.worlds)
        fg.build(m)
        sts = {}
        for name, sc in bundled.items():
            st = ScenarioStudy(name, sc, MPCS, sweeps, keep_trajectory=False)
            st.build(m)
            sts[name] = st
        return cls(fg, sts)

    @property
    def resolution(self) -> float:
        """The generated worlds' grid (what "1 cell" means on them)."""
        return self.gen.worlds[next(iter(self.gen.worlds))].map.resolution \
            if self.gen.worlds else 0.5

    def points(self, m: Matrix) -> list[tuple[str, dict[str, list[F.FrontPoint]]]]:
        out = []
        res = self.resolution
        seed0 = self.gen.seeds[0]
        for kind in self.gen.kinds:
            pts = {p: F.settings(
                p, self.gen.sweeps, res,
                lambda sw, v, p=p, k=kind: self.gen.rows(m, k, sw, v, p),
                lambda sw, v, p=p, k=kind: self.gen.keys.get((k, sw, v, p, seed0)))
                for p in MPCS}
            out.append((f"{kind} ({len(self.gen.seeds)} worlds)", pts))
        for name, st in self.scenarios.items():
            pts = {p: F.settings(
                p, st.sweeps, st.scenario.map.resolution,
                lambda sw, v, p=p, st=st: [r] if (r := st.row(m, sw, v, p)) else [],
                lambda sw, v, p=p, st=st: st.keys.get((sw, v, p))) for p in MPCS}
            out.append((f"{name} (one run per setting)", pts))
        return out

    def section(self, m: Matrix, margins: stats.Margins, out: Path | None) -> list[str]:
        panels = self.points(m)
        if out is not None:
            F.figure(panels, out / "fronts.png", SHORT)
        L = ["## Fronts: clearance against travel time at matched conservativeness", "",
             "Each MPC's conservativeness knobs, one at a time from its defaults: "
             + "; ".join(f"{sw.name} ({', '.join(SHORT[p] for p in sw.planners)}: "
                         + ", ".join(sw.label(v, self.resolution) for v in sw.values) + ")"
                         for sw in self.gen.sweeps)
             + f". A planner's front is its settings with success >= "
             f"{100 * F.MIN_SUCCESS:.0f} % that no other of its settings beats on both "
             "clearance and time; two fronts are compared at every travel time (the most "
             "clearance a setting no slower keeps) and at every clearance (the shortest "
             "time of a setting that keeps at least as much) where both are defined, with "
             f"the practical margins ({margins.clearance:g} m, {margins.time:g} s).", ""]
        if out is not None:
            L += ["![fronts](fronts.png)", ""]
        for title, pts in panels:
            frs = {p: F.front(ps) for p, ps in pts.items()}
            L.append(f"- **{title}**: " + "; ".join(
                f"{SHORT[a]} vs {SHORT[b]}: " + F.sentence(
                    F.compare_fronts(a, frs[a], b, frs[b]), SHORT, margins.clearance,
                    margins.time)
                for a, b in pairs(MPCS)) + ".")
        L += ["", "Every setting (success over all runs; clearance and time over the "
              "successful ones):", "", *self.table(panels)]
        return L + [""]

    @staticmethod
    def table(panels) -> list[str]:
        out = ["| where | planner | setting | runs | success | clearance (m) | time (s) | "
               "on the front |", "|" + " --- |" * 8]
        for title, pts in panels:
            for p, ps in pts.items():
                fr = F.front(ps)
                for q in ps:
                    out.append(f"| {title} | {SHORT[p]} | {q.setting} | {q.runs} | "
                               f"{100 * q.success:.0f} % | "
                               f"{'-' if q.clearance is None else f'{q.clearance:.2f}'} | "
                               f"{'-' if q.time is None else f'{q.time:.1f}'} | "
                               f"{'yes' if q in fr else 'no'} |")
        return out

    def dc_section(self, m: Matrix) -> list[str]:
        """MPC-DC's two obstacle models side by side on every place of the fronts: the
        default tile model against ref. [24]'s one fitted ellipse per component."""
        rows = []
        for title, pts in self.points(m):
            by = {q.setting: q for q in pts.get("mpc-dc", [])}
            e24 = next((q for s, q in by.items() if s.startswith("dc_model")), None)
            if e24 is None or "default" not in by:
                continue
            for model, q in (("tiles (default)", by["default"]), ("ellipses, ref. [24]", e24)):
                c = "-" if q.clearance is None else f"{q.clearance:.2f}"
                t = "-" if q.time is None else f"{q.time:.1f}"
                rows.append(f"| {title} | {model} | {q.runs} | {100 * q.success:.0f} % | {c} | "
                            f"{t} |")
        if not rows:
            return []
        from planner.studies.sensitivity import planner_defaults

        d = planner_defaults("mpc-dc")
        return ["## MPC-DC: the tile model and ref. [24]'s ellipses", "",
                f"`dc_model=tiles` (the default: {d['tile']:g} m pieces, each in its enclosing "
                f"{d['dc_shape']}, exact distance) against `dc_model=ellipses` (one ellipse "
                "fitted to each detected component, the distance from its equation); success "
                "over all "
                "runs, clearance and time over the successful ones:", "",
                "| where | model | runs | success | clearance (m) | time (s) |",
                "|" + " --- |" * 6, *rows, ""]
