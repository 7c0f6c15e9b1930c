"""Matched conservativeness (docs/comparison.md, "Fronts"): each MPC's conservativeness
knob swept one at a time (gamma for all three; the hull radius for MPC-FMCBF and
MPC-APFCBF; rho0 for MPC-APFCBF; tile size and shape, and ref. [24]'s one ellipse per
component, for MPC-DC), each setting a point
(mean travel time, mean minimum clearance, success rate) on a world kind or a bundled
scenario. A planner's *front* is its settings that no other of its settings beats on
both clearance and time, among those that succeeded on at least MIN_SUCCESS of the
worlds (the others are drawn, hollow, and left out).

Two fronts are compared as step functions: at a travel time t, the most clearance a
planner keeps with a setting no slower than t; at a clearance c, the shortest time of a
setting that keeps at least c. Over the times (clearances) of both fronts' points where
both are defined, one planner *keeps more clearance at equal time* (is *faster at equal
clearance*) when it is ahead by at least the practical margin at one of them and behind
by as much at none, the two are *equal* when every difference is within the margin, and
the fronts *cross* when each is ahead somewhere.

Means are over the successful runs (stats.successful), the one rule of the study; the
clearance is the vehicle's centre's (a hull run's clearance plus its hull radius).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.studies.sensitivity import CELL, MPCS, Sweep
from planner.studies.stats import successful

MIN_SUCCESS = 0.9
"""Settings below this success rate are not on a front (a setting that fails a tenth of
the worlds is not a way to buy clearance)."""


def front_sweeps() -> tuple[Sweep, ...]:
    """The knobs: each Sweep varies its planners' runs only (not joint)."""
    return (
        Sweep("gamma", (0.035, 0.07, 0.15, 0.35), MPCS),
        Sweep("hull", (0.25, 0.5, 0.75, 1.0), ("mpc-fmcbf", "mpc-apfcbf"), " m",
              scenario_path="vehicle.radius"),
        Sweep("rho0", (CELL, 1.0, 2.5), ("mpc-apfcbf",), " m"),
        Sweep("tile", (CELL, 2.0, 4.0), ("mpc-dc",), " m"),
        Sweep("ellipse tile", (2.0, 4.0), ("mpc-dc",), " m", param="tile",
              fixed=(("dc_shape", "ellipse"),)),
        Sweep("dc_model", ("ellipses",), ("mpc-dc",)),  # ref. [24]'s model
    )


@dataclass(frozen=True)
class FrontPoint:
    planner: str
    setting: str
    runs: int
    success: float
    clearance: float | None  # mean over the successful runs, m
    time: float | None  # mean travel time over the successful runs, s

    @property
    def usable(self) -> bool:
        return (self.clearance is not None and self.time is not None
                and self.success >= MIN_SUCCESS)


def point(planner: str, setting: str, rows: Sequence[dict[str, Any]], hull: float = 0.0
          ) -> FrontPoint | None:
    """The setting's point from its runs (None without runs). `hull`: the runs' hull
    radius, added back to their clearance (which the simulator measures from the hull):
    the hull is a knob here, the vehicle the paper's point, so every front measures the
    clearance of the vehicle's centre."""
    if not rows:
        return None
    ok = [r for r in rows if successful(r)]
    cs = [float(r["min_clearance"]) + hull for r in ok if r.get("min_clearance") is not None]
    ts = [float(r["travel_time"]) for r in ok if r.get("travel_time") is not None]
    return FrontPoint(planner, setting, len(rows), len(ok) / len(rows),
                      sum(cs) / len(cs) if cs else None, sum(ts) / len(ts) if ts else None)


def settings(planner: str, sweeps: Sequence[Sweep], res: float,
             rows_of: Callable[[str, Any], list[dict[str, Any]]],
             key_of: Callable[[str, Any], Any]) -> list[FrontPoint]:
    """Every setting of the planner's knobs as a point: its defaults first ("default"),
    then each sweep value that is not the default run. `rows_of(sweep, value)` gives the
    rows (sweep "base", value None: the defaults), `key_of` the matrix key of a run."""
    out = []
    base = point(planner, "default", rows_of("base", None))
    if base is not None:
        out.append(base)
    base_key = key_of("base", None)
    for sw in sweeps:
        if planner not in sw.planners:
            continue
        for v in sw.values:
            k = key_of(sw.name, v)
            if k is None or k == base_key:
                continue
            hull = float(v) if sw.scenario_path == "vehicle.radius" else 0.0
            p = point(planner, f"{sw.name} {sw.label(v, res)}", rows_of(sw.name, v), hull)
            if p is not None:
                out.append(p)
    return out


def front(points: Sequence[FrontPoint]) -> list[FrontPoint]:
    """The usable points that no other usable point beats on both clearance (>=) and
    time (<=), one of them strictly; sorted by time."""
    use = [p for p in points if p.usable]
    out = [p for p in use if not any(
        q.clearance >= p.clearance and q.time <= p.time
        and (q.clearance > p.clearance or q.time < p.time) for q in use)]
    return sorted(out, key=lambda p: (p.time, -p.clearance))


def clearance_at(fr: Sequence[FrontPoint], t: float) -> float | None:
    """The most clearance of a front setting no slower than t (None: none is)."""
    cs = [p.clearance for p in fr if p.time <= t]
    return max(cs) if cs else None


def time_for(fr: Sequence[FrontPoint], c: float) -> float | None:
    """The shortest time of a front setting that keeps at least c (None: none does)."""
    ts = [p.time for p in fr if p.clearance >= c]
    return min(ts) if ts else None


@dataclass(frozen=True)
class FrontComparison:
    a: str
    b: str
    at_time: tuple[tuple[float, float, float], ...]  # (t, clearance a, clearance b)
    at_clearance: tuple[tuple[float, float, float], ...]  # (c, time a, time b)

    def side(self, which: str, margin: float) -> str:
        """'a', 'b', 'equal', 'mixed' or 'n/a' for "time" (clearance at equal time) or
        "clearance" (time at equal clearance): 'a' when a is ahead by at least the margin
        somewhere and behind by as much nowhere, 'mixed' when each is ahead somewhere
        (the fronts cross), 'equal' when every difference is within the margin."""
        if which == "time":
            d = [ca - cb for _, ca, cb in self.at_time]
        else:
            d = [tb - ta for _, ta, tb in self.at_clearance]  # > 0: a is faster
        if not d:
            return "n/a"
        up, down, _ = _count(d, margin)
        if up and down:
            return "mixed"
        return "a" if up else "b" if down else "equal"


def compare_fronts(a: str, fa: Sequence[FrontPoint], b: str, fb: Sequence[FrontPoint]
                   ) -> FrontComparison:
    times = sorted({p.time for p in (*fa, *fb)})
    at_time = tuple((t, ca, cb) for t in times
                    if (ca := clearance_at(fa, t)) is not None
                    and (cb := clearance_at(fb, t)) is not None)
    levels = sorted({p.clearance for p in (*fa, *fb)})
    at_c = tuple((c, ta, tb) for c in levels
                 if (ta := time_for(fa, c)) is not None and (tb := time_for(fb, c)) is not None)
    return FrontComparison(a, b, at_time, at_c)


def _count(d: Sequence[float], margin: float) -> tuple[int, int, int]:
    """(ahead, behind, within the margin) among the differences (> 0: the first ahead)."""
    up = sum(x >= margin and x > 0 for x in d)
    down = sum(x <= -margin and x < 0 for x in d)
    return up, down, len(d) - up - down


def sentence(fc: FrontComparison, names: dict[str, str], margin_m: float, margin_s: float
             ) -> str:
    """What the two fronts say, at equal time and at equal clearance: the overall side,
    how many of the common points each is ahead at, and the range of differences."""
    na, nb = names.get(fc.a, fc.a), names.get(fc.b, fc.b)
    views = (  # (view, points, a - b at each (> 0: a ahead), margin, words, unit, digits)
        ("time", fc.at_time, [ca - cb for _, ca, cb in fc.at_time], margin_m,
         ("at equal time", "keeps more clearance (never less)", "the same clearance",
          "ahead", "times", "s", "m"), 1, 2),
        ("clearance", fc.at_clearance, [tb - ta for _, ta, tb in fc.at_clearance], margin_s,
         ("at equal clearance", "is faster (never slower)", "the same time", "faster",
          "clearances", "m", "s"), 2, 1))
    parts = []
    for view, pts, d, margin, w, kd, dd in views:
        if not d:
            parts.append(f"no common {'travel time' if view == 'time' else 'clearance'}")
            continue
        up, down, eq = _count(d, margin)
        unit = w[6]
        head = {"a": f"{w[0]} {na} {w[1]}", "b": f"{w[0]} {nb} {w[1]}",
                "equal": f"{w[0]} {w[2]} within {margin:g} {unit}",
                "mixed": f"{w[0]} the fronts cross"}[fc.side(view, margin)]
        sign = 1 if view == "time" else -1  # report a - b in the metric's own sense
        lo, hi = min(sign * x for x in d), max(sign * x for x in d)
        parts.append(f"{head} ({na} {w[3]} at {up}, {nb} at {down}, within the margin at "
                     f"{eq} of {len(d)} {w[4]} from {pts[0][0]:.{kd}f} to {pts[-1][0]:.{kd}f} "
                     f"{w[5]}; {na} - {nb} {lo:+.{dd}f} to {hi:+.{dd}f} {unit})")
    return "; ".join(parts)


COLOURS = {"mpc-fmcbf": "#d62728", "mpc-apfcbf": "#ff7f0e", "mpc-dc": "#8c564b"}


def figure(panels: Sequence[tuple[str, dict[str, list[FrontPoint]]]], path: str | Path,
           names: dict[str, str], dpi: int = 80) -> None:
    """One panel per place: every setting (filled: on the front's footing, success >=
    MIN_SUCCESS; hollow: below), each front as a step line, labels beside the points."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.4 * rows), dpi=dpi,
                             squeeze=False)
    for ax, (title, pts) in zip(axes.ravel(), panels, strict=False):
        for planner, ps in pts.items():
            c = COLOURS.get(planner, "#333333")
            for p in ps:
                if p.time is None or p.clearance is None:
                    continue
                ax.plot([p.time], [p.clearance], "o", ms=5, mec=c,
                        mfc=c if p.usable else "none")
                ax.annotate(p.setting.replace("default", "d"), (p.time, p.clearance),
                            fontsize=5.5, xytext=(3, 2), textcoords="offset points", color=c)
            fr = front(ps)
            if fr:
                xs, ys = [fr[0].time], [fr[0].clearance]
                for q in fr[1:]:
                    best = max(ys[-1], q.clearance)
                    xs += [q.time, q.time]
                    ys += [ys[-1], best]
                ax.plot(xs, ys, "-", color=c, lw=1.2, label=names.get(planner, planner))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("mean travel time (s)", fontsize=8)
        ax.set_ylabel("mean min clearance (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(f"Clearance against travel time, each knob one at a time (filled: success "
                 f">= {100 * MIN_SUCCESS:.0f} %; lines: the fronts)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
