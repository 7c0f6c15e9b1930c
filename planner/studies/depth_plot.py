"""Figures of a 3D run (matplotlib, no display): the plan view (the seabed's height, the
obstacles' footprints, the path coloured by depth) and the section along the path (the
vehicle's height, the seabed under it, the surface, the barrier h on the vertical
section). `auv-sandbox run --out` writes it for a 3D world; the depth study uses it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import shapely  # noqa: E402

from planner.world.grid3d import vertical_section  # noqa: E402


def _outline(ax, geom, **kw) -> None:
    for poly in shapely.get_parts(geom):
        if poly.geom_type == "Polygon":
            ax.plot(*poly.exterior.xy, **kw)


def plan_view(ax, sim: Any, label: str | None = None, color: str | None = None,
              seabed: bool = True) -> None:
    """The seabed's height (filled contours), the obstacles' footprints (full-height
    black, partial grey, movers red at t = 0) and the path (coloured by height, or in
    `color`)."""
    w, g = sim.world, sim.world.grid
    if seabed:
        X, Y = g.plane.mesh()
        H = w.seabed.height(X, Y)
        if float(H.max() - H.min()) > 1e-6:
            cs = ax.contourf(X, Y, H, 16, cmap="Blues_r", alpha=0.9)
            ax.figure.colorbar(cs, ax=ax, fraction=0.046, pad=0.04, label="seabed z (m)")
        else:  # a flat seabed: one colour, its height in the corner
            ax.set_facecolor("#cfe3f3")
            ax.text(0.99, 0.02, f"flat seabed at z = {float(H.min()):g} m", ha="right",
                    transform=ax.transAxes, fontsize=7)
    _outline(ax, w.geometry.full.union, color="black", lw=1.2)
    for p in w.geometry.partial:
        _outline(ax, p.shape, color="dimgray", lw=1.0, ls="--")
    for m in w.movers:
        _outline(ax, m.plane.shape0, color="#c03030", lw=1.0)
    tr = sim.trajectory
    if color is None:
        sc = ax.scatter(tr.x, tr.y, c=tr.z, s=2, cmap="plasma", zorder=4)
        ax.figure.colorbar(sc, ax=ax, location="bottom", fraction=0.05, pad=0.14,
                           label="vehicle z (m)")
    else:
        ax.plot(tr.x, tr.y, color=color, lw=1.5, zorder=4, label=label)
    s, gl = sim.scenario.start, sim.scenario.goal
    ax.plot([s.x], [s.y], "o", color="lime", mec="black", ms=7, zorder=5)
    ax.plot([gl.x], [gl.y], "*", color="red", mec="black", ms=11, zorder=5)
    ax.set_xlim(0, sim.scenario.map.width)
    ax.set_ylim(0, sim.scenario.map.height)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def section_view(ax, sim: Any) -> None:
    """The barrier h on the vertical section along the path, the vehicle's height, the
    seabed under the path and the surface."""
    w, g = sim.world, sim.world.grid
    tr = sim.trajectory
    xy = np.column_stack([tr.x, tr.y])
    pl = sim.planner
    s, pts, h = vertical_section(pl.barrier.h, g, xy)
    im = ax.pcolormesh(s, g.zs, np.clip(h, -1, 1), cmap="viridis", vmin=-1, vmax=1,
                       shading="nearest")
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="barrier h (known map)")
    ax.plot(s, w.seabed.height(pts[:, 0], pts[:, 1]), color="saddlebrown", lw=1.5,
            label="seabed")
    along = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(tr.x), np.diff(tr.y)))])
    ax.plot(along, tr.z, color="#ff4040", lw=1.6, label="vehicle")
    ax.axhline(w.geometry.top, color="navy", lw=1.0, label="surface")
    ax.set_xlabel("along the path (m)")
    ax.set_ylabel("z (m)")
    ax.legend(loc="lower right", fontsize=7)


def depth_run_figure(sim: Any, path: str | Path, title: str | None = None) -> None:
    """Write a PNG of a 3D run: the plan view beside the section along the path."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5.6), dpi=100)
    plan_view(a, sim)
    section_view(b, sim)
    m = sim.result().metrics
    fig.suptitle(title or f"{sim.scenario.name}: {m.planner}, {m.status}, "
                 f"{m.path_length:.1f} m, {m.travel_time:.1f} s, clearance "
                 f"{m.min_clearance} m (seabed/surface {m.min_depth_clearance} m)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
