"""The study's solver noise, behind its practical margins (stats.Margins): every MPC
planner's default run on the first worlds of each generated kind and on the bundled
scenarios, run again with the CasADi solver (`solver=casadi`) instead of the sampled
search. The two solve the same eq. 5; what one changes in clearance and travel time on
the same world is what a planner comparison cannot resolve."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.studies import stats
from planner.studies.sensitivity import MPCS, GeneratedStudy, Matrix, ScenarioStudy

SOLVER = {"solver": "casadi"}


@dataclass
class NoiseStudy:
    seeds: int = 10  # the first this many worlds of each kind
    pairs: list[tuple[tuple, tuple, str]] = field(default_factory=list)  # (base, casadi, where)

    def build(self, m: Matrix, gen: GeneratedStudy, scenarios: dict[str, ScenarioStudy]
              ) -> None:
        bases = [(gen.keys[(k, "base", None, p, s)], k) for k in gen.kinds
                 for s in list(gen.seeds)[:self.seeds] for p in MPCS
                 if (k, "base", None, p, s) in gen.keys]
        bases += [(st.keys[("base", None, p)], name) for name, st in scenarios.items()
                  for p in MPCS if ("base", None, p) in st.keys]
        for key, where in bases:
            t = m.tasks[key]
            other = m.add(key[0], t.scenario_json, t.planner, {**t.params, **SOLVER},
                          dict(t.labels))
            self.pairs.append((key, other, where))

    def rows(self, m: Matrix) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        return [(m[a], m[b]) for a, b, _ in self.pairs]

    def margins(self, m: Matrix) -> tuple[stats.Margins, dict[str, Any]]:
        return stats.noise_margins(self.rows(m))

    def table(self, m: Matrix, places: Sequence[str]) -> list[str]:
        """Per place: pairs, both succeeded, median and max |difference| per metric."""
        out = ["| where | runs | both succeeded | clearance: median / max (m) | "
               "time: median / max (s) |", "| --- | --- | --- | --- | --- |"]
        for where in places:
            ps = [(m[a], m[b]) for a, b, w in self.pairs if w == where]
            if not ps:
                continue
            _, fig = stats.noise_margins(ps)
            c, t = fig["clearance"], fig["time"]
            out.append(f"| {where} | {fig['pairs']} | {fig['both_succeeded']} | "
                       f"{_f(c['median'], 3)} / {_f(c['max'], 3)} | "
                       f"{_f(t['median'], 2)} / {_f(t['max'], 2)} |")
        return out


def _f(v: float | None, d: int) -> str:
    return "-" if v is None else f"{v:.{d}f}"
