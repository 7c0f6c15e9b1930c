"""Figures of a run (matplotlib, no display needed): map, barrier field, arrival-time
contours, path, start and goal."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import shapely  # noqa: E402

from planner.fields.arrival_time import arrival_time  # noqa: E402
from planner.fields.barrier import fmm_static_barrier  # noqa: E402
from planner.planners.base import HasFields  # noqa: E402
from planner.world.grid import seed_phi  # noqa: E402

if TYPE_CHECKING:
    from planner.sim.simulation import Simulation


def _draw_geom(ax, geom, **kw) -> None:
    for poly in shapely.get_parts(geom):
        if poly.geom_type != "Polygon":
            continue
        x, y = poly.exterior.xy
        ax.fill(x, y, **kw)


def run_figure(sim: Simulation, path: str | Path, title: str | None = None) -> None:
    """Write a PNG of the run: known map, h, T_C contours, the path, start and goal (a
    3D world: planner/studies/depth_plot.py's plan view and section)."""
    if sim.scenario.is_3d:
        from planner.studies.depth_plot import depth_run_figure

        return depth_run_figure(sim, path, title)
    w = sim.world
    g = w.grid
    known = sim.sonar.known
    pl = sim.planner
    barrier, arrival = (pl.barrier, pl.arrival) if isinstance(pl, HasFields) else (None, None)
    arrival = arrival.complete() if arrival is not None else None  # the whole map
    if barrier is None or arrival is None:
        phi = seed_phi(known.occ, w.raster.sd, g.res)
        barrier = fmm_static_barrier(phi, g)
        arrival = arrival_time(known.occ, g, (sim.scenario.goal.x, sim.scenario.goal.y))
    fig, ax = plt.subplots(figsize=(7.5, 7), dpi=110)
    extent = (g.x0 - g.res / 2, g.xs[-1] + g.res / 2, g.y0 - g.res / 2, g.ys[-1] + g.res / 2)
    im = ax.imshow(np.clip(barrier.h, 0, 1), origin="lower", extent=extent, cmap="viridis",
                   vmin=0, vmax=1, alpha=0.85)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="barrier h")
    T = np.where(known.occ, np.nan, arrival.T)
    finite = T[np.isfinite(T) & (T < arrival.unreachable_value)]
    if finite.size:
        levels = np.linspace(0, float(finite.max()), 16)[1:]
        ax.contour(g.xs, g.ys, T, levels=levels, colors="white", linewidths=0.5, alpha=0.6)
    _draw_geom(ax, w.geometry.union, color="#bbbbbb", zorder=2)
    occ_y, occ_x = np.nonzero(known.occ)
    ax.scatter(g.x0 + occ_x * g.res, g.y0 + occ_y * g.res, s=0.3, c="black", zorder=3,
               label="known obstacle cells")
    tr = sim.trajectory
    for m in w.movers:
        _draw_geom(ax, m.at(0.0), color="#e07070", alpha=0.35, zorder=3)
        _draw_geom(ax, m.at(tr.t[-1]), color="#c03030", alpha=0.8, zorder=3)
    ax.plot(tr.x, tr.y, color="#ff4040", lw=1.6, zorder=4, label="path")
    s, gl = sim.scenario.start, sim.scenario.goal
    ax.plot([s.x], [s.y], "o", color="lime", mec="black", ms=8, zorder=5, label="start")
    ax.plot([gl.x], [gl.y], "*", color="red", mec="black", ms=13, zorder=5, label="goal")
    ax.set_xlim(0, sim.scenario.map.width)
    ax.set_ylim(0, sim.scenario.map.height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = sim.result().metrics
    clear = "-" if m.min_clearance is None else f"{m.min_clearance:.2f} m"
    ax.set_title(title or f"{sim.scenario.name}: {m.planner}, {m.status}, "
                 f"{m.path_length:.1f} m, clearance {clear}", fontsize=10)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
