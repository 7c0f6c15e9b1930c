"""Verdicts of the paper's orderings from sensitivity runs (docs/comparison.md,
"reproduce").

An ordering "A keeps more clearance than B" is measured at each value of a swept
parameter: the clearance-only view (the multi-criteria verdicts are stats.py's). On
paired worlds (generated worlds by seed, a bundled scenario's jittered starts) the
measure is the mean of the paired difference clearance(A) - clearance(B) over the worlds
both planners succeeded on (`stats.successful`: a run that collided, stalled or timed
out has no clearance), with a Student-t 95 % interval; on a bundled scenario's own start
it is the single difference. At each value the ordering *holds* (interval above 0, or a
single difference above the tie margin, the solver noise measured by the study),
*fails* (below) or is a *tie*. Over a parameter's values it holds, fails, or *depends
on* the parameter, flipping between two adjacent values; the threshold printed is where
the linearly interpolated mean difference crosses zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from planner.studies.compare import mean_ci
from planner.studies.stats import successful


@dataclass(frozen=True)
class Point:
    """The ordering at one parameter value: mean difference and its interval."""

    value: Any
    diff: float | None  # None: nothing to compare (no pair of runs)
    lo: float | None
    hi: float | None
    n: int
    tie: float = 0.0  # single runs: a difference below this is a tie (m)

    @property
    def state(self) -> str:
        if self.diff is None:
            return "n/a"
        if self.n <= 1:
            if abs(self.diff) < self.tie or self.diff == 0.0:
                return "tie"
            return "holds" if self.diff > 0 else "fails"
        if self.lo is not None and self.lo > 0:
            return "holds"
        if self.hi is not None and self.hi < 0:
            return "fails"
        return "tie"


def clearance(row: dict[str, Any] | None) -> float | None:
    """A run's clearance for an ordering: its minimum clearance when it succeeded, None
    otherwise (a collision, a stall or a timeout: the one rule, stats.successful)."""
    if not successful(row):
        return None
    c = row.get("min_clearance")
    return None if c is None else float(c)


def paired(a_rows: Sequence[dict[str, Any]], b_rows: Sequence[dict[str, Any]], value: Any,
           key: str = "seed") -> Point:
    """The paired difference clearance(A) - clearance(B) over the worlds present in both
    that both succeeded on."""
    b_by = {r[key]: r for r in b_rows}
    diffs: list[float] = []
    for a in a_rows:
        b = b_by.get(a[key])
        ca, cb = clearance(a), clearance(b)
        if ca is not None and cb is not None:
            diffs.append(ca - cb)
    if not diffs:
        return Point(value, None, None, None, 0)
    m, lo, hi = mean_ci(diffs)
    return Point(value, m, lo, hi, len(diffs))


def single(a: dict[str, Any] | None, b: dict[str, Any] | None, value: Any,
           tie: float = 0.0) -> Point:
    """One run each (a bundled scenario's own start); `tie`: the margin below which the
    difference is a tie."""
    ca, cb = clearance(a), clearance(b)
    if ca is None or cb is None:
        return Point(value, None, None, None, 0)
    d = ca - cb
    return Point(value, d, d, d, 1, tie)


def zero_crossing(x0: float, y0: float, x1: float, y1: float) -> float:
    """x where the line through (x0, y0), (x1, y1) crosses y = 0."""
    if y1 == y0:
        return (x0 + x1) / 2
    return x0 + (x1 - x0) * (0 - y0) / (y1 - y0)


def interpolate_to(xs: Sequence[float], ys: Sequence[float | None], target: float
                   ) -> float | None:
    """The first x (in the given order) where the piecewise-linear y(x) reaches
    `target`, or None when it never does within the grid."""
    pts = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None]
    for (x0, y0), (x1, y1) in zip(pts, pts[1:], strict=False):
        if (y0 - target) == 0:
            return x0
        if (y0 - target) * (y1 - target) < 0 or (y1 - target) == 0:
            return zero_crossing(x0, y0 - target, x1, y1 - target)
    return None


@dataclass(frozen=True)
class Verdict:
    param: str
    state: str  # holds | fails | depends | tie | n/a
    text: str
    points: tuple[Point, ...]


def _v(value: Any, unit: str) -> str:
    return f"{value:g}{unit}" if isinstance(value, float | int) else f"{value}"


def verdict(param: str, points: Sequence[Point], unit: str = "") -> Verdict:
    """holds / fails at every value, or depends on `param` (the flips named)."""
    pts = [p for p in points if p.state != "n/a"]
    if not pts:
        return Verdict(param, "n/a", "not measured", tuple(points))
    states = {p.state for p in pts}
    if len(states) == 1:
        s = states.pop()
        word = {"holds": "holds", "fails": "fails", "tie": "tie"}[s]
        return Verdict(param, s, f"{word} at every {param} tried", tuple(points))
    flips = []
    for a, b in zip(pts, pts[1:], strict=False):
        if a.state == b.state:
            continue
        where = f"{a.state} at {param} = {_v(a.value, unit)}, {b.state} at {_v(b.value, unit)}"
        num = all(isinstance(p.value, float | int) for p in (a, b))
        if num and a.diff is not None and b.diff is not None and a.diff * b.diff < 0:
            x = zero_crossing(float(a.value), a.diff, float(b.value), b.diff)
            where += f" (difference crosses 0 at {param} ~ {x:.3g}{unit})"
        flips.append(where)
    return Verdict(param, "depends", f"depends on {param}: " + "; ".join(flips), tuple(points))


def overall(default: Point, verdicts: Sequence[Verdict]) -> str:
    """One line for the orderings table: the state at the defaults, then every swept
    parameter the ordering depends on."""
    dep = [v.text for v in verdicts if v.state == "depends"]
    base = default.state if default.state != "n/a" else "not measured"
    if not dep:
        return base
    return f"{base} at the defaults; " + "; ".join(dep)


def fmt_point(p: Point, digits: int = 2) -> str:
    if p.diff is None:
        return "-"
    if p.n <= 1:
        return f"{p.diff:+.{digits}f}"
    lo = "-" if p.lo is None or not math.isfinite(p.lo) else f"{p.lo:+.{digits}f}"
    hi = "-" if p.hi is None or not math.isfinite(p.hi) else f"{p.hi:+.{digits}f}"
    return f"{p.diff:+.{digits}f} [{lo}, {hi}]"
