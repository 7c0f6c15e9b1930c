"""What each panel widget does: a session intent queued on the tab's worker, or a change
of the tab's `ViewState`. Callbacks are `async` (run in order on viser's loop) and only
read their widget and queue the work. One function per part of the panel: the run
buttons on top, then one per tab."""

from __future__ import annotations

import math
from typing import Any

from planner.planners.base import ParamError
from server.live.layers import SPEEDS, FieldKind
from server.live.tools import Tool

# The panel imports this module to wire its widgets, so it is typed here by name only.
Panel = Any


def wire(p: Panel) -> None:
    wire_run_buttons(p)
    wire_world_tab(p)
    wire_run_tab(p)
    wire_view_tab(p)
    wire_compare_tab(p)


def wire_run_buttons(p: Panel) -> None:
    s, sub = p.view.session, p.view.submit

    @p.play_btns.on_click
    async def _(_e) -> None:
        act = {"Play": s.runs.play, "Pause": s.runs.pause, "Step": s.runs.step_once,
               "Reset": s.runs.reset}[p.play_btns.value]
        sub(act)


def wire_world_tab(p: Panel) -> None:
    _wire_tools(p)
    _wire_selection(p)
    _wire_start_goal(p)
    _wire_files(p)


def _wire_tools(p: Panel) -> None:
    v, sub = p.view, p.view.submit
    ed = v.editor

    @p.tool_dd.on_update
    async def _(_e) -> None:
        sub(lambda: ed.set_tool(Tool(p.tool_dd.value)))

    @p.close_btn.on_click
    async def _(_e) -> None:
        sub(lambda: ed.tool.close() if hasattr(ed.tool, "close") else None)

    @p.cancel_btn.on_click
    async def _(_e) -> None:
        sub(lambda: ed.tool.cancel())


def _wire_selection(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    @p.vel_btn.on_click
    async def _(_e) -> None:
        idx, vx, vy = v.state.selected, float(p.vx_in.value), float(p.vy_in.value)
        if idx is not None:
            sub(lambda: s.world.set_velocity(idx, vx, vy))

    @p.del_btn.on_click
    async def _(_e) -> None:
        idx = v.state.selected
        if idx is not None:
            v.state.selected = None
            sub(lambda: (s.world.remove_obstacle(idx), p.show_selection()))


def _wire_start_goal(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    @p.heading_slider.on_update
    async def _(_e) -> None:
        h = math.radians(p.heading_slider.value)
        st = v.scenario.start
        if abs(h - st.heading) > 1e-3:
            sub(lambda: s.world.set_start(st.x, st.y, h))

    @p.tol_in.on_update
    async def _(_e) -> None:
        tol = float(p.tol_in.value)
        g = v.scenario.goal
        if abs(tol - g.tolerance) > 1e-9:
            sub(lambda: s.world.set_goal(g.x, g.y, tol))


def _wire_files(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit
    files, notify = v.files, v.notices.notify

    @p.undo_btn.on_click
    async def _(_e) -> None:
        sub(lambda: s.world.undo() or notify("Undo", "Nothing to undo."))

    @p.load_btn.on_click
    async def _(_e) -> None:
        name = p.bundled_dd.value
        sub(lambda: (s.world.load_bundled(name), files.after_load()))

    @p.new_btn.on_click
    async def _(_e) -> None:
        sub(lambda: (s.world.new_world(), files.after_load()))

    @p.upload_btn.on_upload
    async def _(_e) -> None:
        f = p.upload_btn.value
        sub(lambda: files.upload(f.name, f.content))

    @p.coast_btn.on_click
    async def _(_e) -> None:
        bbox, size = p.coast_bbox.value, float(p.coast_size.value)

        def run() -> None:
            def progress(msg: str) -> None:
                p.rest_md.content = f"Importing the coast: {msg} ..."
            try:
                sc = s.world.import_coast(bbox, size, progress)
            finally:
                p.rest_md.content = ""
            files.after_load()
            notify("Coast loaded", f"{sc.name}: {size:g} x {size:g} m", "green")
        sub(run)

    @p.save_btn.on_click
    async def _(_e) -> None:
        sub(files.download)

    @p.rest_btn.on_click
    async def _(_e) -> None:
        sub(files.send_job)


def wire_run_tab(p: Panel) -> None:
    _wire_planner(p)
    _wire_params(p)
    _wire_sensing(p)
    _wire_candidates(p)


def _wire_planner(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    @p.speed_dd.on_update
    async def _(_e) -> None:
        sp = SPEEDS[p.speed_dd.value]
        sub(lambda: s.runs.set_speed(sp))

    @p.planner_dd.on_update
    async def _(_e) -> None:
        name = p.planner_dd.value

        def apply() -> None:
            if name != v.frame().planner:  # not the echo of sync_inputs
                s.runs.set_planner(name)
                p.sync_inputs(v.frame())
        sub(apply)


def _wire_params(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    def make(name: str, handle):
        async def cb(_e) -> None:
            value = int(handle.value) if name == "horizon" else handle.value

            def apply() -> None:
                if v.frame().params.get(name) == value:
                    return
                try:
                    s.runs.set_params({name: value})
                except ParamError:
                    p.sync_inputs(v.frame())
                    raise
            sub(apply)
        return cb

    for name, handle in p.param_in.items():
        handle.on_update(make(name, handle))


def _wire_sensing(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    @p.sonar_in.on_update
    async def _(_e) -> None:
        r = float(p.sonar_in.value)
        if abs(r - v.scenario.sensing.sonar_range) > 1e-9:
            sub(lambda: s.world.set_sensing(sonar_range=r))

    @p.sensing_dd.on_update
    async def _(_e) -> None:
        mode = p.sensing_dd.value
        if mode != v.scenario.sensing.mode:
            sub(lambda: s.world.set_sensing(mode=mode))


def _wire_candidates(p: Panel) -> None:
    v, s, sub = p.view, p.view.session, p.view.submit

    @p.cand_cb.on_update
    async def _(_e) -> None:
        v.state.show_candidates = p.cand_cb.value
        v.state.changed()
        if v.state.show_candidates:
            sub(s.runs.pause)
        sub(v.camera.set)

    @p.seek_btn.on_click
    async def _(_e) -> None:
        def seek() -> None:
            if v.frame().main.status == "running":
                # the next break, not the one shown: the search starts one step ahead
                s.runs.step_once()
            bad = s.runs.seek_barrier_break()
            if bad is None:
                v.notices.notify("No barrier break found", "The run ended (or 600 steps "
                                 "passed) without a step whose candidates break the "
                                 "barrier.", "orange")
            else:
                if not v.state.show_candidates:
                    p.cand_cb.value = True
                    v.state.show_candidates = True
                    v.state.changed()
                v.frame()
                v.camera.set()  # onto the vehicle where it is now
        sub(seek)


def wire_view_tab(p: Panel) -> None:
    v = p.view

    @p.field_dd.on_update
    async def _(_e) -> None:
        v.state.field = FieldKind(p.field_dd.value)
        v.state.changed()

    async def switches(_e) -> None:
        st = v.state
        st.show_predicted, st.show_sonar = p.pred_cb.value, p.sonar_cb.value
        st.show_trail, st.show_numbers = p.trail_cb.value, p.numbers_cb.value
        st.changed()

    for cb in (p.pred_cb, p.sonar_cb, p.trail_cb, p.numbers_cb):
        cb.on_update(switches)


def wire_compare_tab(p: Panel) -> None:
    s, sub = p.view.session, p.view.submit

    @p.cmp_btn.on_click
    async def _(_e) -> None:
        names = [n for n, c in p.cmp_cb.items() if c.value and n != s.runs.planner]
        sub(lambda: s.runs.set_compare(names))
