"""The View tab's legend: what every layer on the map shows, in its colours (the tab's
palette) and units, with the numbers of the world and planner in effect (pure functions
of a frame: no viser)."""

from __future__ import annotations

from server.live import render
from server.live.layers import FieldKind, ViewState
from server.live.layers.candidates import BARRIER_ONLY, BREAKS, OK
from server.live.layers.palette import Palette
from server.live.layers.tracks import HULL, TRACK
from server.session.frame import Frame


def swatch(rgb) -> str:
    return "<span style='color:#{:02x}{:02x}{:02x}'>■</span>".format(*rgb)


def field_legend(kind: FieldKind, vr: tuple[float, float] | None,
                 d_clip: float | None, px: float | None = None) -> str:
    """The field layer's colour bar in words: what it shows, its range and unit; `px`,
    metres per screen pixel at the tab's camera, says when the band is too thin to see."""
    if vr is None:
        return "**Field layer: none.** Plain water."
    lo, hi = vr
    if kind is FieldKind.BARRIER:
        clip = f"{d_clip:.2f} m" if d_clip is not None else "d_clip"
        return (f"**Barrier h** (no unit), {lo:.2f} (left, dark) to {hi:.2f} (right, "
                f"yellow): 0 on an obstacle, growing with the distance d to the nearest "
                f"known one, flat at 1 beyond the clip distance d_clip = {clip}; "
                f"{swatch(render.CONTOUR)} the dark line is where d = d_clip (the barrier "
                "acts only inside it)." + (
                    " The band is narrower than 3 screen pixels at this camera: zoom in "
                    "(View tab, Zoom) or click the map for a read-out."
                    if px is not None and d_clip is not None and d_clip < 3 * px else ""))
    return (f"**Arrival time T_C** (m: the fast-marching arrival from the goal at unit "
            f"speed, a distance as in the paper), {lo:.1f} m (left, dark, near the goal) "
            f"to {hi:.1f} m (right, yellow); obstacles and water it cannot reach are left "
            "out of the range.")


def map_key(fr: Frame, state: ViewState, pal: Palette) -> str:
    """Every layer, one line each, with its colour and units."""
    sc, p = fr.scenario, fr.params
    size = max(sc.map.width, sc.map.height) / 100.0  # world.map_size
    lines = [
        f"{swatch(render.WATER)} water; in local sensing, water the sonar has not swept "
        "yet is dimmed.",
        f"{swatch(render.KNOWN)} obstacle cells the sonar has found, "
        f"{swatch(render.OBSTACLE)} those not yet seen.",
        f"{swatch(pal.static)} static and {swatch(pal.moving)} moving obstacles (true "
        "outlines, numbered as in the file: #3 is obstacles[3]); "
        f"{swatch(pal.mover_arrow)} a mover's arrow is 5 s of its motion (its length in m "
        f"is 5 x its speed in m/s), its thin outlines where it will be over the horizon "
        f"({fr.horizon_s:.1f} s).",
        f"{swatch(pal.start)} start (drag it; the knob turns the heading), "
        f"{swatch(pal.goal)} goal, its ring the goal tolerance "
        f"({sc.goal.tolerance:g} m).",
        f"{swatch(pal.run(0))} the vehicle (an arrowhead {3.0 * size:.1f} m long) and its "
        f"trail; {swatch(pal.plan)} its predicted horizon: the MPC's "
        f"{p.get('horizon', '?')} poses, {fr.horizon_s:.1f} s ahead.",
        f"{swatch(pal.sonar)} the sonar's range, a ring of {sc.sensing.sonar_range:g} m "
        f"({sc.sensing.mode} sensing). {swatch(pal.hit)} a cross: where a run collided.",
    ]
    if len(fr.runs) > 1:
        lines.append("Compare runs: " + ", ".join(
            f"{swatch(pal.run(j))} {j + 1} {r.planner}" for j, r in enumerate(fr.runs)) +
            " (run 1 drawn widest, below; each next one thinner, above).")
    if state.show_candidates:
        lines.append(f"Inside one step: {swatch(OK)} meets the barrier and no-reversing "
                     f"constraints, {swatch(BARRIER_ONLY)} only the barrier, "
                     f"{swatch(BREAKS)} breaks the barrier (thick), white: the chosen "
                     "rollout.")
    lines.append(f"{swatch(TRACK)} tracks (estimate, velocity over 5 s, k-sigma ellipse "
                 f"in m) and {swatch(HULL)} the hull (radius {sc.vehicle.radius:g} m), "
                 "when their layers are on; the current's arrows: see above.")
    lines.append("Click the map with the Select tool for a read-out of h, T_C (m) and d "
                 "(m, to the nearest known obstacle) at that point.")
    return "**Map key.**\n\n" + "\n".join(f"- {line}" for line in lines)
