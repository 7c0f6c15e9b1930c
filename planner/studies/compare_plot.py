"""Figures of comparisons (matplotlib, no display): every planner's path over one map,
and each metric against a swept parameter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from planner.contract.scenario import Scenario  # noqa: E402
from planner.studies.plot import _draw_geom  # noqa: E402

COLOURS = {"astar": "#1f77b4", "fmm": "#17becf", "qlearning": "#9467bd",
           "mpc-apfcbf": "#ff7f0e", "mpc-dc": "#8c564b", "mpc-fmcbf": "#d62728"}
SWEEP_METRICS = ("min_clearance", "path_length", "travel_time", "infeasible_steps")


def overlay_figure(scenario: Scenario, rows: list[dict[str, Any]], path: str | Path,
                   title: str | None = None, dpi: int = 90) -> None:
    """All paths (rows with a `trajectory`) over the scenario's true obstacles."""
    from planner.world.geometry import moving_obstacles, static_union

    geom = static_union(scenario)
    fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=dpi)
    if not geom.empty:
        _draw_geom(ax, geom.union, color="#9a9a9a", zorder=1)
    t_end = max((r["trajectory"]["t"][-1] for r in rows if "trajectory" in r), default=0.0)
    for m in moving_obstacles(scenario):
        _draw_geom(ax, m.at(0.0), color="#e07070", alpha=0.3, zorder=1)
        _draw_geom(ax, m.at(t_end), color="#c03030", alpha=0.6, zorder=1)
    for r in rows:
        tr = r.get("trajectory")
        if tr is None:
            continue
        c = r.get("min_clearance")
        lab = (f"{r['planner']}: {r['status']}, {r['path_length']:.1f} m, "
               f"clr {'-' if c is None else f'{c:.2f}'} m")
        ax.plot(tr["x"], tr["y"], lw=1.3, color=COLOURS.get(r["planner"]), label=lab, zorder=3)
    s, g = scenario.start, scenario.goal
    ax.plot([s.x], [s.y], "o", color="lime", mec="black", ms=7, zorder=4)
    ax.plot([g.x], [g.y], "*", color="red", mec="black", ms=12, zorder=4)
    ax.set_xlim(0, scenario.map.width)
    ax.set_ylim(0, scenario.map.height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or scenario.name, fontsize=10)
    ax.legend(loc="upper left", fontsize=6.5, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def sweep_figure(rows: list[dict[str, Any]], names: list[str], path: str | Path,
                 title: str = "", dpi: int = 90) -> None:
    """Each metric against the first swept parameter (one line per value of the rest)."""
    x_name, rest = names[0], names[1:]
    fig, axes = plt.subplots(1, len(SWEEP_METRICS), figsize=(3.2 * len(SWEEP_METRICS), 3.0),
                             dpi=dpi)
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[n] for n in rest), []).append(r)
    for ax, metric in zip(axes, SWEEP_METRICS, strict=True):
        for key, rs in groups.items():
            xs = [r[x_name] for r in rs]
            ys = [np.nan if r.get(metric) is None else r[metric] for r in rs]
            lab = ", ".join(f"{n}={v}" for n, v in zip(rest, key, strict=True)) or None
            numeric = all(isinstance(v, int | float) for v in xs)
            ax.plot(xs if numeric else [str(v) for v in xs], ys, "o-", label=lab)
        ax.set_xlabel(x_name)
        ax.set_title(metric, fontsize=9)
        ax.grid(alpha=0.3)
    if rest:
        axes[0].legend(fontsize=6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
