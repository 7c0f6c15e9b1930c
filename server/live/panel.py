"""The side panel of one tab: its widgets call session intents (through the tab's worker
queue) or change the tab's `ViewState`; `update(frame)` shows the frame's numbers.

Layout: Play / Pause / Step / Reset on top, where a rewrapping status line cannot move
them; then the status line and the World, Run, View and Compare tabs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import viser

from planner.contract.scenario import bundled_names
from planner.planners.base import available, params_schema, planner_class
from server.live import render
from server.live.beyond_panel import BeyondControls
from server.live.layers import SPEEDS, FieldKind
from server.live.tools import Tool
from server.session.frame import Frame

# The view (server/live/view.py) imports this module, so it is typed here by name only.
ClientView = Any

PARAMS = ("gamma", "alpha_clip", "horizon", "u_max", "r_max")
# hide viser's own "File uploaded successfully." (a refused file must show only the refusal)
CSS = ("<style>.mantine-Notification-root:has(.tabler-icon-check){display:none!important}"
       "</style>")


def heading_deg(heading: float) -> float:
    """A heading in radians as the slider shows it: degrees in [-180, 180] (a file may
    give any angle, e.g. 5.629 rad = 322.5 deg = -37.5 deg)."""
    return round((math.degrees(heading) + 180.0) % 360.0 - 180.0, 1)


def param_range(cls: type, name: str) -> tuple[float | None, float | None, float]:
    """(min, max, step) of a parameter's widget, read from its JSON Schema (the bounds
    of `planner.params.<name>`, e.g. MPCParams.horizon: 1 to 500): an open bound moves
    one step inside, onto the step grid; None where the parameter has no bound."""
    prop = params_schema(cls)["properties"][name]
    prop = next((b for b in prop.get("anyOf", ()) if b.get("type") != "null"), prop)
    d = prop["default"] if prop.get("default") is not None else prop.get("minimum", 1.0)
    is_int = prop.get("type") == "integer"
    step = 1 if is_int else 10.0 ** (math.floor(math.log10(abs(d) or 1.0)) - 1)

    def on_grid(v: float, up: bool) -> float:
        k = math.ceil(v / step - 1e-9) if up else math.floor(v / step + 1e-9)
        return k * step if is_int else round(k * step, 12)

    lo = hi = None
    if "minimum" in prop:
        lo = on_grid(prop["minimum"], up=True)
    elif "exclusiveMinimum" in prop:
        lo = on_grid(prop["exclusiveMinimum"] + step / 2, up=True)
    if "maximum" in prop:
        hi = on_grid(prop["maximum"], up=False)
    elif "exclusiveMaximum" in prop:
        hi = on_grid(prop["exclusiveMaximum"] - step / 2, up=False)
    return lo, hi, step


def _span(lo: float | None, hi: float | None) -> str:
    if lo is not None and hi is not None:
        return f"{lo:g} to {hi:g}"
    return f"at least {lo:g}" if lo is not None else f"at most {hi:g}" if hi is not None \
        else "any value"


class Panel:
    def __init__(self, view: ClientView, fr: Frame):
        self.view = view
        self.gui = gui = view.client.gui
        self._plot_time = 0.0
        self._last: dict[str, Any] = {}
        gui.add_html(CSS)
        self.play_btns = gui.add_button_group("Run", ("Play", "Pause", "Step", "Reset"))
        self.status_md = gui.add_markdown("")
        self.beyond = BeyondControls(view)
        tabs = gui.add_tab_group()
        with tabs.add_tab("World", icon=viser.Icon.PENCIL):
            self._world_tab(fr)
        with tabs.add_tab("Run", icon=viser.Icon.PLAYER_PLAY):
            self._run_tab(fr)
        with tabs.add_tab("View", icon=viser.Icon.EYE):
            self._view_tab()
        with tabs.add_tab("Compare", icon=viser.Icon.CHART_LINE):
            gui.add_markdown("Run more planners on the same world at once; each path has "
                             "its own colour and number. A compare planner runs with its "
                             "own default parameters (as `auv-sandbox run FILE --planner "
                             "NAME`).")
            self.cmp_cb = {p: gui.add_checkbox(p, False) for p in available()}
            self.cmp_btn = gui.add_button("Apply (restarts the runs)",
                                          icon=viser.Icon.ARROWS_SPLIT)
            self.cmp_md = gui.add_markdown("")
        from server.live.wiring import wire

        wire(self)

    # -- building --------------------------------------------------------------------------
    def _world_tab(self, fr: Frame) -> None:
        gui, sc = self.gui, fr.scenario
        self.tool_dd = gui.add_dropdown("Tool", tuple(t.value for t in Tool),
                                        initial_value=Tool.SELECT.value)
        self.tool_hint = gui.add_markdown(self.view.tool.hint)
        with gui.add_folder("Drawing"):
            self.close_btn = gui.add_button("Close polygon", icon=viser.Icon.POLYGON)
            self.cancel_btn = gui.add_button("Cancel drawing", color="gray")
            self.brush_slider = gui.add_slider("Brush radius (m)", 0.5, 10.0, 0.5, 2.0)
        with gui.add_folder("Selected obstacle"):
            self.sel_md = gui.add_markdown("Nothing selected: pick the Select tool and click "
                                           "an obstacle.")
            self.vx_in = gui.add_number("velocity x (m/s)", 0.0, step=0.05)
            self.vy_in = gui.add_number("velocity y (m/s)", 0.0, step=0.05)
            self.vel_btn = gui.add_button("Set velocity", icon=viser.Icon.ARROW_RIGHT)
            self.del_btn = gui.add_button("Delete obstacle", color="red",
                                          icon=viser.Icon.TRASH)
        with gui.add_folder("Start and goal"):
            self.heading_slider = gui.add_slider("Start heading (deg)", -180.0, 180.0, 1.0,
                                                 heading_deg(sc.start.heading))
            self.tol_in = gui.add_number("Goal tolerance (m)", sc.goal.tolerance, min=0.1,
                                         max=20.0, step=0.1)
        self.beyond.world_section(fr)
        with gui.add_folder("World file"):
            self.undo_btn = gui.add_button("Undo last edit", icon=viser.Icon.ARROW_BACK_UP)
            names = bundled_names()
            self.bundled_dd = gui.add_dropdown("Bundled scenario", names, initial_value=(
                sc.name if sc.name in names else names[0]))
            self.load_btn = gui.add_button("Load bundled", icon=viser.Icon.FOLDER_OPEN)
            self.new_btn = gui.add_button("New empty world", icon=viser.Icon.FILE_PLUS)
            self.upload_btn = gui.add_upload_button(
                "Upload scenario file", icon=viser.Icon.UPLOAD,
                mime_type=".json,.yaml,.yml,application/json")
            self.save_btn = gui.add_button("Save / download", icon=viser.Icon.DOWNLOAD)
            self.rest_btn = gui.add_button("Send to REST API as batch job",
                                           icon=viser.Icon.SEND,
                                           disabled=self.view.live.submit_job is None)
            self.rest_md = gui.add_markdown("")
        with gui.add_folder("Real coast", expand_by_default=False):
            self.coast_bbox = gui.add_text("bbox (lon,lat,lon,lat)",
                                           "15.20,43.80,15.21,43.81",
                                           hint="lon_min,lat_min,lon_max,lat_max in degrees")
            self.coast_size = gui.add_number("size (m)", 100.0, min=10.0, max=250.0,
                                             step=10.0)
            self.coast_btn = gui.add_button("Import coast", icon=viser.Icon.WORLD)

    def _run_tab(self, fr: Frame) -> None:
        gui, sc = self.gui, fr.scenario
        self.speed_dd = gui.add_dropdown("Speed", tuple(SPEEDS), initial_value="1x (real time)")
        self.planner_dd = gui.add_dropdown("Planner", tuple(available()),
                                           initial_value=fr.planner)
        self.param_in: dict[str, Any] = {}
        cls = planner_class("mpc-fmcbf").Params
        with gui.add_folder("Parameters (next step)"):
            for name in PARAMS:
                lo, hi, step = param_range(cls, name)
                self.param_in[name] = gui.add_number(
                    name, fr.params.get(name, getattr(cls(), name)), min=lo, max=hi,
                    step=step, hint=f"{_span(lo, hi)} (the planner's own bounds)")
            self.sonar_in = gui.add_number("sonar range (m)", sc.sensing.sonar_range,
                                           min=1.0, max=500.0, step=1.0)
            self.sensing_dd = gui.add_dropdown("Sensing", ("local", "global"),
                                               initial_value=sc.sensing.mode)
        self.readout_md = gui.add_markdown("")
        self.plot = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
            ({"label": "t (s)"},
             {"label": "speed (m/s)", "stroke": "#d03030", "width": 2},
             {"label": "h", "stroke": "#2a7ab0", "width": 2},
             {"label": "clearance (m)", "stroke": "#2e9a4a", "width": 2, "scale": "m"}),
            scales={"x": {"time": False}, "y": {"auto": True}, "m": {"auto": True}},
            axes=({}, {"scale": "y"}, {"scale": "m", "side": 1, "grid": {"show": False}}),
            title="speed, h and clearance", aspect=1.6)
        with gui.add_folder("Inside one step"):
            self.cand_cb = gui.add_checkbox("Show candidate rollouts", False,
                                            hint="At a paused step: every (u, r) the MPC "
                                            "weighed, coloured by the barrier test")
            self.seek_btn = gui.add_button("Jump ahead to a barrier break",
                                           icon=viser.Icon.PLAYER_TRACK_NEXT)
            self.cand_md = gui.add_markdown("Pause (or Step), then tick the box.")

    def _view_tab(self) -> None:
        gui = self.gui
        self.field_dd = gui.add_dropdown("Field layer", tuple(k.value for k in FieldKind),
                                         initial_value=FieldKind.BARRIER.value)
        self.legend_img = gui.add_image(render.colour_bar(), label="colour map", format="png")
        self.legend_md = gui.add_markdown("")
        self.pred_cb = gui.add_checkbox("Predicted horizon", True)
        self.sonar_cb = gui.add_checkbox("Sonar disk", True)
        self.trail_cb = gui.add_checkbox("Trail", True)
        self.numbers_cb = gui.add_checkbox("Obstacle numbers", True)
        self.beyond.view_section()
        gui.add_markdown(
            "**Map key.** Orange cells: obstacles the sonar has found. Dark cells: obstacles "
            "not yet seen. Dimmed water: not yet seen. Grey shapes: true obstacle outlines, "
            "numbered as in the file (`#3` is `obstacles[3]`); blue arrows and ghosts: moving "
            "obstacles' velocity and positions over the horizon. Green disc: start (drag it; "
            "drag the small knob to turn the heading). Red ring: goal (drag it). A red cross: "
            "where a run collided.")

    # -- reading the widgets ---------------------------------------------------------------
    def brush_radius(self) -> float:
        return float(self.brush_slider.value)

    def show_selection(self) -> None:
        v = self.view
        sc, i = v.scenario, v.state.selected
        if i is None or i >= len(sc.obstacles):
            v.state.selected = None
            self.sel_md.content = "Nothing selected."
            return
        o = sc.obstacles[i]
        desc = {"polygon": lambda: f"polygon, {len(o.points)} vertices",
                "circle": lambda: f"circle, r = {o.radius:.2f} m",
                "raster": lambda: "raster"}[o.kind]()
        self.sel_md.content = f"**obstacles[{i}]** (#{i} on the map): {desc}"
        vel = getattr(o, "velocity", None) or (0.0, 0.0)
        self.vx_in.value, self.vy_in.value = float(vel[0]), float(vel[1])

    def sync_inputs(self, fr: Frame) -> None:
        """Widgets back to the session's values (after a load or a refused value)."""
        for name, handle in self.param_in.items():
            handle.disabled = name not in fr.params
            if name in fr.params and handle.value != fr.params[name]:
                handle.value = fr.params[name]
        if self.planner_dd.value != fr.planner:
            self.planner_dd.value = fr.planner
        sc = fr.scenario
        self.heading_slider.value = heading_deg(sc.start.heading)
        self.tol_in.value = sc.goal.tolerance
        self.sonar_in.value = sc.sensing.sonar_range
        self.sensing_dd.value = sc.sensing.mode

    def legend(self, kind: FieldKind, vr: tuple[float, float] | None) -> None:
        if vr is None:
            self.legend_md.content = "No field layer: plain water."
            self.legend_img.visible = False
            return
        self.legend_img.visible = True
        unit = "" if kind is FieldKind.BARRIER else " m (arrival distance, as the paper's t_c)"
        self.legend_md.content = (
            f"**{kind.value}**: {vr[0]:.2f} (left, dark) to {vr[1]:.2f} (right, yellow){unit}. "
            + ("h is 0 on obstacles and grows to 1 beyond the clip distance."
               if kind is FieldKind.BARRIER else "Low near the goal."))

    # -- showing a frame -------------------------------------------------------------------
    def _set(self, handle, key: str, text: str) -> None:
        if self._last.get(key) != text:
            self._last[key] = text
            handle.content = text

    def update(self, fr: Frame, plot: bool) -> None:
        from server.live.text import candidates_text, metrics_markdown, readout_text, status_text

        self._set(self.status_md, "status", status_text(fr, self.view.session.id))
        self._set(self.readout_md, "readout", readout_text(fr.readouts))
        if plot and len(fr.history[0]) >= 2:
            self.plot.data = fr.history
        self._set(self.cmp_md, "table", metrics_markdown(fr.table))
        self.beyond.update(fr)
        if self.view.state.show_candidates:
            shown = self.view.cand_layer.shown
            self._set(self.cand_md, "cand", candidates_text(
                shown if shown is not None and not fr.playing else fr))
