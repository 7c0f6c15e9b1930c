"""The panel's texts, made from a `Frame` (pure functions: no viser)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from server.live import render
from server.session.frame import Frame


def _f(v, fmt=".2f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else format(v, fmt)


def status_text(fr: Frame, session_id: str) -> str:
    if fr.message:
        msg = fr.message
    elif fr.playing:
        msg = "Running."
    elif fr.main.k > 0:
        msg = f"Paused at t = {fr.main.t:.1f} s: Play or Step to go on, Reset to restart."
    else:
        msg = "Paused. Draw, then press Play."
    return f"**{fr.scenario.name}** · session `{session_id}` · {msg}"


def readout_rows(r: dict[str, Any]) -> list[tuple[str, str]]:
    """The main run's read-outs as (name, value with its unit) rows."""
    fb = f" · fallback {r['fallback']}" if r["fallback"] else ""
    return [("time", f"{_f(r['t'], '.1f')} s"), ("speed", f"{_f(r['speed'])} m/s"),
            ("distance to goal", f"{_f(r['distance_to_goal'], '.1f')} m"),
            ("h at vehicle", _f(r["h"], ".3f")),
            ("min clearance", f"{_f(r['min_clearance'])} m"),
            ("solver", f"{r['solver_status']}{fb}"),
            ("step time", f"{_f(r['step_ms'])} ms"),
            ("infeasible steps", str(r["infeasible_steps"])),
            ("status", f"{r['status']} ({r['planner']})")]


def readout_text(r: dict[str, Any]) -> str:
    rows = readout_rows(r)
    rows[-1] = ("status", f"**{r['status']}** ({r['planner']})")
    if r["fallback"]:
        rows[5] = ("solver", f"{r['solver_status']} · fallback **{r['fallback']}**")
    return "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)


def metrics_markdown(rows) -> str:
    lines = ["| # | planner | status | time s | path m | min clear. m | infeasible | "
             "median ms |", "|---|---|---|---|---|---|---|---|"]
    edited = False
    for j, r in enumerate(rows):
        col = "#{:02x}{:02x}{:02x}".format(*render.RUN_COLOURS[j % len(render.RUN_COLOURS)])
        med = (r.get("step_time_ms") or {}).get("median")
        mark = " (edited mid-run\\*)" if r.get("edited") else ""
        edited |= bool(r.get("edited"))
        lines.append(f"| <span style='color:{col}'>■</span> {j + 1} | {r['planner']} | "
                     f"{r['status']}{mark} | {_f(r['t'], '.1f')} | "
                     f"{_f(r['path_length'], '.1f')} | {_f(r['min_clearance'])} | "
                     f"{r['infeasible_steps']} | {_f(med)} |")
    if edited:
        lines.append("\n\\* the world was edited during this run: its numbers are not those "
                     "of the saved file. Reset to run the edited world from the start.")
    return "\n".join(lines)


def candidates_text(fr: Frame, barrier_steps: tuple[int, ...] | None = None) -> str:
    """What the candidates drawn from `fr` show; `barrier_steps`: the steps found breaking
    the barrier so far (the session's, newer than `fr`'s when the drawing is older)."""
    if fr.playing:
        return "Pause to see the candidates of one step."
    if fr.candidates_error:
        return fr.candidates_error
    c = fr.candidates
    if c is None:
        return "Computing the candidates ..."
    ok, nr = c["cbf_ok"], c["no_reversing_ok"]
    if len(ok) == 0:
        return "This planner returned no candidates."
    steps = fr.barrier_steps if barrier_steps is None else barrier_steps
    seen = ", ".join(str(k) for k in steps[-8:])
    found = f" Steps found breaking the barrier: {seen}." if seen else ""
    return (
        f"Step {c['k']} at t = {c['t']:.1f} s: **{len(ok)}** candidate (u, r) rollouts. "
        f"<span style='color:#28c83c'>**{int((ok & nr).sum())}**</span> meet the barrier "
        f"and no-reversing constraints, "
        f"<span style='color:#e0a000'>**{int((ok & ~nr).sum())}**</span> meet only the "
        f"barrier, <span style='color:#e61e1e'>**{int((~ok).sum())}**</span> violate the "
        f"barrier h(x+) >= (1 - gamma) h(x) (worst margin "
        f"{_f(float(np.min(c['cbf_margin'])) if len(c['cbf_margin']) else None, '.4f')}). "
        f"White: the chosen one (u = {c['u_cmd']:.2f} m/s, r = {c['r_cmd']:.3f} rad/s)."
        f"{found}")
