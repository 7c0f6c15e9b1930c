"""Paired hypothesis tests and the multi-criteria verdicts of `auv-sandbox reproduce`
(docs/comparison.md, "Verdicts").

Two planners A and B run on the same worlds (generated worlds paired by seed, a bundled
scenario's jittered starts paired by their index). Four criteria compare them:

- **success** (reached the goal without a collision) and **collisions**: McNemar's exact
  test on the discordant worlds (one planner succeeded or collided, the other not): under
  "no difference" each discordant world falls to A with probability 1/2, so the two-sided
  p value is the binomial test's (`scipy.stats.binomtest`); the effect is the difference
  of the two rates over all paired worlds;
- **clearance** and **time** (travel time): on the worlds both planners succeeded on, the
  mean paired difference A - B with a Student-t 95 % interval and the paired t test's p.

One rule for unfinished runs everywhere (`successful`): a run that collided, stalled or
timed out has no clearance and no travel time; it counts only in the success and
collision rates.

The p values of every test of a study form one family, corrected by Holm's step-down
method (`holm`). A criterion *favours* a planner when its Holm-adjusted p is below ALPHA
and its effect is at least the practical margin (`Margins`: what changing the MPC's
solver changes on the same world, measured by the study); then the pair's verdict is
"A dominates B" (something favours A, nothing favours B), "B dominates A", a
"trade-off" (something favours each: the gains named against the costs) or "no
difference".
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

ALPHA = 0.05
CRITERIA = ("success", "collisions", "clearance", "time")
HIGHER_IS_BETTER = {"success": True, "collisions": False, "clearance": True, "time": False}


def successful(row: dict[str, Any] | None) -> bool:
    """Reached the goal without a collision: the runs whose clearance and time count."""
    return bool(row) and bool(row.get("reached")) and not row.get("collided")


def mcnemar_exact(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p value from the discordant counts (A only, B only)."""
    n = a_only + b_only
    if n == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(a_only, n, 0.5, alternative="two-sided").pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p values, in the input order: the i-th smallest times
    (m - i), made non-decreasing, capped at 1."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    out = [1.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        out[i] = running
    return out


def paired_t(diffs: Sequence[float]) -> tuple[float, float, float, float] | None:
    """Mean of the paired differences, its Student-t 95 % interval and the two-sided p
    of the one-sample t test against 0; None without a difference. One difference, or
    differences all equal, give p = 1 when they are 0 and p = 0 otherwise only with
    more than one (a constant non-zero difference over several worlds)."""
    n = len(diffs)
    if n == 0:
        return None
    mean = math.fsum(diffs) / n
    if n == 1:
        return mean, mean, mean, 1.0
    var = math.fsum((d - mean) ** 2 for d in diffs) / (n - 1)
    if var == 0.0:
        return mean, mean, mean, 1.0 if mean == 0.0 else 0.0
    from scipy import stats

    se = math.sqrt(var / n)
    t = mean / se
    half = float(stats.t.ppf(0.975, n - 1)) * se
    return mean, mean - half, mean + half, float(2 * stats.t.sf(abs(t), n - 1))


@dataclass(frozen=True)
class Margins:
    """Practical margins: a difference smaller than these is not a difference of the
    method (measured from the solver noise, `noise_margins`). Rates have none: a
    significant difference in success or collisions counts at any size."""

    clearance: float = 0.0  # m
    time: float = 0.0  # s
    how: str = ""  # how they were measured (one sentence for the report)

    def of(self, criterion: str) -> float:
        return {"clearance": self.clearance, "time": self.time}.get(criterion, 0.0)


@dataclass(frozen=True)
class Criterion:
    """One criterion of one pair: the effect A - B, its interval, the raw and the
    Holm-adjusted p value."""

    name: str
    effect: float | None  # A - B (rates: fraction of the paired worlds)
    lo: float | None
    hi: float | None
    p: float
    n: int  # discordant worlds (rates) or worlds both succeeded on (clearance, time)
    counts: tuple[int, int] | None = None  # rates: (A only, B only)
    margin: float = 0.0
    p_adj: float | None = None
    rates: tuple[float, float] | None = None  # rates: A's and B's over the paired worlds

    def favours(self, alpha: float = ALPHA) -> str | None:
        """'a', 'b' or None: significant after Holm and at least the margin."""
        if self.effect is None or self.p_adj is None or self.p_adj >= alpha:
            return None
        if abs(self.effect) < self.margin or self.effect == 0.0:
            return None
        return "a" if (self.effect > 0) == HIGHER_IS_BETTER[self.name] else "b"


@dataclass(frozen=True)
class Comparison:
    """Planners a and b on the paired worlds of one place (a kind or a scenario)."""

    where: str
    a: str
    b: str
    n: int  # paired worlds
    criteria: dict[str, Criterion] = field(default_factory=dict)

    def verdict(self, alpha: float = ALPHA, names: dict[str, str] | None = None) -> str:
        """'A dominates B (...)', 'B dominates A (...)', 'trade-off (...)', 'no difference'."""
        nm = names or {}
        na, nb = nm.get(self.a, self.a), nm.get(self.b, self.b)
        fa = [c for c in self.criteria.values() if c.favours(alpha) == "a"]
        fb = [c for c in self.criteria.values() if c.favours(alpha) == "b"]
        if not fa and not fb:
            return "no difference"
        if fa and not fb:
            return f"{na} dominates {nb} ({', '.join(effect_text(c) for c in fa)})"
        if fb and not fa:
            return f"{nb} dominates {na} ({', '.join(effect_text(c, -1) for c in fb)})"
        # a trade-off, told from the side that gains clearance (else from A's)
        sign, gains, costs, who = 1, fa, fb, na
        if any(c.name == "clearance" for c in fb):
            sign, gains, costs, who = -1, fb, fa, nb
        return (f"trade-off ({who} {', '.join(effect_text(c, sign) for c in gains)} for "
                f"{', '.join(effect_text(c, sign) for c in costs)})")

    def state(self, alpha: float = ALPHA) -> str:
        """The verdict's kind: 'a', 'b', 'trade-off' or 'none'."""
        fa = any(c.favours(alpha) == "a" for c in self.criteria.values())
        fb = any(c.favours(alpha) == "b" for c in self.criteria.values())
        return "trade-off" if fa and fb else "a" if fa else "b" if fb else "none"


def effect_text(c: Criterion, sign: int = 1) -> str:
    """'+0.51 m clearance', '+4.0 s', '-18 % success' (the effect times `sign`)."""
    e = sign * (c.effect or 0.0)
    if c.name == "clearance":
        return f"{e:+.2f} m clearance"
    if c.name == "time":
        return f"{e:+.1f} s"
    return f"{100 * e:+.0f} % {c.name}"


def compare(where: str, a: str, b: str, a_rows: Iterable[dict[str, Any]],
            b_rows: Iterable[dict[str, Any]], margins: Margins, key: str = "seed"
            ) -> Comparison:
    """The four criteria of a and b on the worlds present in both (paired by `key`),
    with raw p values (`apply_holm` adjusts them over the family)."""
    b_by = {r[key]: r for r in b_rows}
    pairs = [(r, b_by[r[key]]) for r in a_rows if r[key] in b_by]
    n = len(pairs)
    crit: dict[str, Criterion] = {}
    for name, test in (("success", successful), ("collisions", lambda r: bool(r["collided"]))):
        ya = [test(ra) for ra, _ in pairs]
        yb = [test(rb) for _, rb in pairs]
        a_only = sum(x and not y for x, y in zip(ya, yb, strict=True))
        b_only = sum(y and not x for x, y in zip(ya, yb, strict=True))
        eff = (a_only - b_only) / n if n else None
        crit[name] = Criterion(name, eff, eff, eff, mcnemar_exact(a_only, b_only),
                               a_only + b_only, (a_only, b_only), margins.of(name),
                               rates=(sum(ya) / n, sum(yb) / n) if n else None)
    both = [(ra, rb) for ra, rb in pairs if successful(ra) and successful(rb)]
    for name, metric in (("clearance", "min_clearance"), ("time", "travel_time")):
        diffs = [float(ra[metric]) - float(rb[metric]) for ra, rb in both
                 if ra.get(metric) is not None and rb.get(metric) is not None]
        t = paired_t(diffs)
        crit[name] = (Criterion(name, None, None, None, 1.0, 0, None, margins.of(name))
                      if t is None else
                      Criterion(name, t[0], t[1], t[2], t[3], len(diffs), None,
                                margins.of(name)))
    return Comparison(where, a, b, n, crit)


def apply_holm(comparisons: Sequence[Comparison]) -> tuple[list[Comparison], int]:
    """Every criterion's p adjusted by Holm over all the criteria of all the comparisons
    (the family); returns the comparisons and the family's size."""
    flat = [(i, name) for i, c in enumerate(comparisons) for name in c.criteria]
    adj = holm([comparisons[i].criteria[name].p for i, name in flat])
    out = [dict(c.criteria) for c in comparisons]
    for (i, name), p in zip(flat, adj, strict=True):
        out[i][name] = replace(out[i][name], p_adj=p)
    return [replace(c, criteria=cr) for c, cr in zip(comparisons, out, strict=True)], len(flat)


def quantile(values: Sequence[float], q: float) -> float | None:
    """The q-quantile with linear interpolation between order statistics (numpy's
    default), None when empty."""
    v = sorted(values)
    if not v:
        return None
    pos = q * (len(v) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


NOISE_QUANTILE = 0.9


def noise_margins(pairs: Sequence[tuple[dict[str, Any], dict[str, Any]]],
                  q: float = NOISE_QUANTILE) -> tuple[Margins, dict[str, Any]]:
    """Margins from pairs of runs of the same planner on the same world with two solvers
    (the default sampled search and CasADi): the q-quantile of the absolute differences
    in clearance and in travel time over the pairs both solvers completed. Returns the
    margins and the figures behind them (counts, median and quantile per metric)."""
    ok = [(a, b) for a, b in pairs if successful(a) and successful(b)]
    out: dict[str, Any] = {"pairs": len(pairs), "both_succeeded": len(ok), "quantile": q}
    vals = {}
    for name, metric in (("clearance", "min_clearance"), ("time", "travel_time")):
        d = [abs(float(a[metric]) - float(b[metric])) for a, b in ok]
        vals[name] = quantile(d, q) or 0.0
        out[name] = {"median": quantile(d, 0.5), "q": quantile(d, q),
                     "max": max(d) if d else None}
    how = (f"the {100 * q:.0f}th percentile of |sampled - CasADi| over {len(ok)} runs of "
           "the same planner on the same world with the two solvers")
    return Margins(round(vals["clearance"], 3), round(vals["time"], 2), how), out
