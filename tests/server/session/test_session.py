"""The session logic (one world + its runs) without a browser."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, load_scenario, loads_scenario
from planner.planners.base import ParamError
from server.session.manager import SessionLimitError, SessionManager
from server.session.player import Player
from server.session.session import Session, SessionLimits


@pytest.fixture
def session():
    s = Session(load_scenario("moving-obstacles"))
    yield s
    s.close()


def test_step_advances_the_vehicle_and_records_history(session):
    x0 = session.runs.main.sim.state.x
    for _ in range(5):
        session.runs.step_once()
    assert session.runs.main.sim.k == 5
    assert session.runs.main.sim.state.x != x0
    t, speed, h, clearance = session.frame().history
    assert len(t) == 5 and len(speed) == 5 and len(clearance) == 5
    assert session.frame().readouts["solver_status"] in ("optimal", "infeasible")


class FakeClock:
    """The wall clock a session paces on, moved by the test: playing is then exact."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def until(cond, timeout: float = 60.0) -> None:
    """Wait for `cond()` (the run thread's progress); fails after `timeout` seconds."""
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "the condition never came true"
        time.sleep(0.002)


@pytest.fixture
def clocked():
    clock = FakeClock()
    s = Session(load_scenario("moving-obstacles"), clock=clock)
    yield s, clock
    s.close()


def test_play_runs_in_its_own_thread_and_pause_stops_it(clocked):
    s, clock = clocked
    s.runs.set_speed(20.0)
    s.runs.play()
    clock.now = 1.0  # 20 s of simulated time are due
    until(lambda: s.runs.main.sim.k > 10)
    s.runs.pause()
    assert s.runs.parked.wait(30.0)  # the run thread is back waiting for Play
    k = s.runs.main.sim.k
    clock.now = 100.0  # were it still playing, a thousand more steps would be due
    assert s.runs.parked.is_set() and s.runs.main.sim.k == k
    assert s.frame().playing is False and s.frame().main.k == k


def test_real_time_pacing_follows_the_speed_factor(clocked):
    """Simulated time follows the wall clock times the speed: every step due by the
    clock is taken, and the next one waits."""
    s, clock = clocked
    dt = s.runs.main.sim.planner_dt
    s.runs.set_speed(1.0)
    s.runs.play()
    clock.now = 1.0
    until(lambda: s.runs.main.sim.t > 1.0 + 1e-9)
    t1 = s.runs.main.sim.t
    assert t1 <= 1.0 + dt + 1e-9  # the clock stands still: no step beyond the due one
    s.runs.set_speed(4.0)  # re-anchored at (1.0 s wall, t1 simulated)
    clock.now = 1.5  # 0.5 s of wall time at 4x: 2 s of simulated time
    until(lambda: s.runs.main.sim.t > t1 + 2.0 + 1e-9)
    assert s.runs.main.sim.t <= t1 + 2.0 + dt + 1e-9
    s.runs.pause()


def test_a_simulation_says_how_far_behind_real_time_it_is(clocked):
    """behind_s: how long the next step is overdue; 0 once every step due is taken,
    growing while none comes, None when paused or at "max" speed."""
    s, clock = clocked
    assert s.runs.behind_s() is None  # not playing
    s.runs.set_speed(1.0)
    s.runs.play()
    clock.now = 1.0
    until(lambda: s.runs.main.sim.t > 1.0 + 1e-9)
    assert s.runs.behind_s() == 0.0  # kept up
    p = Player()
    p.play()
    assert p.wait_s(0.0, 10.0) == 0.0  # anchored at (10 s wall, 0 s simulated)
    assert p.behind_s(0.0, 10.5) == pytest.approx(0.5)  # no step for half a second
    assert p.behind_s(0.6, 10.5) == 0.0  # ahead: the next step waits
    p.set_speed(2.0)
    p.wait_s(0.6, 10.5)
    assert p.behind_s(0.6, 11.0) == pytest.approx(0.5)  # wall seconds, at any speed
    p.set_speed(math.inf)  # "max": clamped, not real time
    p.wait_s(0.6, 11.0)
    assert p.behind_s(0.6, 20.0) is None
    p.set_speed(1.0)
    p.pause()
    assert p.behind_s(0.6, 20.0) is None
    s.runs.pause()


def test_the_listing_says_what_the_frame_says(session):
    for _ in range(3):
        session.runs.step_once()
    fr, ls = session.frame(), session.listing()
    assert ls == {"id": session.id, "scenario": fr.scenario.name, "planner": fr.planner,
                  "runs": [r.planner for r in fr.runs], "playing": False, "t": fr.main.t,
                  "behind_s": None, "status": fr.main.status, "steps": fr.steps,
                  "obstacles": len(fr.scenario.obstacles), "params": session.runs.params}
    assert ls["steps"] == 3 and ls["t"] > 0


def test_polygon_edit_reaches_the_scenario_and_the_running_simulation(session):
    session.runs.step_once()
    n = len(session.world.scenario.obstacles)
    concave = [[50, 5], [60, 5], [60, 15], [55, 8], [50, 15]]
    idx = session.world.add_obstacle({"kind": "polygon", "points": concave})
    assert idx == n and session.world.scenario.obstacles[idx].kind == "polygon"
    # the running simulation sees the new world at its next step
    assert session.runs.main.sim.world.geometry.contains([52.0], [6.0])[0]
    k = session.runs.main.sim.k
    session.runs.step_once()
    assert session.runs.main.sim.k == k + 1


def test_invalid_edit_is_refused_and_the_world_kept(session):
    before = session.world.dumps()
    st = session.world.scenario.start
    with pytest.raises(ScenarioError) as exc:
        session.world.add_obstacle({"kind": "circle", "center": [st.x, st.y], "radius": 2.0})
    assert "start" in str(exc.value)
    assert session.world.dumps() == before
    assert not session.world.can_undo


def test_invalid_upload_names_the_field_and_keeps_the_world(session):
    before = session.world.dumps()
    bad = before.replace('"radius": 5.0', '"radius": -1.0', 1)
    with pytest.raises(ScenarioError) as exc:
        session.world.load_text(bad)
    assert any("radius" in e for e in exc.value.errors)
    with pytest.raises(ScenarioError):
        session.world.load_text(b"\xff\xfe not json")
    assert session.world.dumps() == before


def test_undo_restores_the_previous_world(session):
    before = session.world.dumps()
    session.world.add_obstacle({"kind": "circle", "center": [60, 30], "radius": 2.0})
    session.world.move_obstacle(0, 1.0, 0.0)
    assert session.world.undo() and session.world.undo()
    assert session.world.dumps() == before
    assert not session.world.undo()


def test_move_velocity_delete_start_goal(session):
    c0 = session.world.scenario.obstacles[0].center
    session.world.move_obstacle(0, 2.0, -1.0)
    assert session.world.scenario.obstacles[0].center == (c0[0] + 2.0, c0[1] - 1.0)
    session.world.set_velocity(0, 0.3, 0.1)
    assert session.world.scenario.obstacles[0].velocity == (0.3, 0.1)
    assert any(m.index == 0 for m in session.runs.main.sim.world.movers)
    session.world.set_velocity(0, 0.0, 0.0)
    assert session.world.scenario.obstacles[0].velocity is None
    n = len(session.world.scenario.obstacles)
    session.world.remove_obstacle(n - 1)
    assert len(session.world.scenario.obstacles) == n - 1
    session.world.set_start(5.0, 5.0, 1.0)
    session.world.set_goal(90.0, 90.0)
    assert session.runs.main.sim.state.x == 5.0  # not started: the run restarts at the new start
    assert (session.world.scenario.goal.x, session.world.scenario.goal.y) == (90.0, 90.0)


def test_brush_paints_and_eraser_clears_raster_cells(session):
    assert session.world.paint([(80.0, 20.0), (82.0, 20.0)], 1.5)
    layer = session.world.scenario.obstacles[-1]
    assert layer.kind == "raster"
    assert session.runs.main.sim.world.geometry.contains([81.0], [20.0])[0]
    assert session.world.paint([(81.0, 20.0)], 5.0, erase=True)
    assert not session.runs.main.sim.world.geometry.contains([81.0], [20.0])[0]
    assert not session.world.paint([(10.0, 90.0)], 1.0, erase=True)  # nothing there


def test_parameter_change_reaches_the_planner_next_step(session):
    session.runs.step_once()
    session.runs.set_params({"gamma": 0.2, "horizon": 10})
    assert session.runs.main.sim.planner.params.gamma == 0.2
    session.runs.step_once()
    assert session.runs.main.last.decision.predicted.shape[0] == 11
    with pytest.raises(ParamError):
        session.runs.set_params({"gamma": 5.0})
    assert session.runs.main.sim.planner.params.gamma == 0.2
    assert loads_scenario(session.world.dumps()).planner.params["gamma"] == 0.2


def test_goal_reached_is_said_plainly():
    sc = load_scenario("convergence")
    s = Session(sc.with_changes(obstacles=[], goal={"x": sc.start.x + 3, "y": sc.start.y,
                                                     "tolerance": 1.0},
                                start={"x": sc.start.x, "y": sc.start.y, "heading": 0.0}))
    events = []
    s.runs.subscribe(events.append)
    for _ in range(200):
        if s.runs.main.sim.done:
            break
        s.runs.step_once()
    assert s.runs.main.status == "reached"
    assert "reached" in events
    assert s.runs.message.startswith("Goal reached")
    s.close()


def test_reset_returns_to_the_start(session):
    for _ in range(3):
        session.runs.step_once()
    session.runs.reset()
    st = session.world.scenario.start
    assert session.runs.main.sim.k == 0
    assert (session.runs.main.sim.state.x, session.runs.main.sim.state.y) == (st.x, st.y)


def test_compare_runs_every_planner_on_the_same_world(session):
    from planner.planners.base import available

    others = [p for p in available() if p != session.runs.planner][:1] or [session.runs.planner]
    session.runs.set_compare(others)
    for _ in range(3):
        session.runs.step_once()
    rows = session.runs.metrics_table()
    assert [r["planner"] for r in rows][0] == session.runs.planner
    assert all(run.sim.k == 3 for run in session.runs.runs)
    with pytest.raises(ParamError):
        session.runs.set_compare(["no-such-planner"])


def test_inside_one_step_candidates_are_marked_by_the_barrier():
    """Each candidate's cbf_ok is the discrete CBF h(x_{i+1}) >= (1 - gamma) h(x_i) along
    its rollout, h read from the run's own barrier field; the seek stops at a state
    where some candidates break it."""
    from planner.world.interp import bilinear

    s = Session(load_scenario("narrow-waterway"))  # static obstacles
    try:
        bad = s.runs.seek_barrier_break()
        assert bad is not None and bad > 0
        k = s.runs.main.sim.k
        c = s.runs.peek_candidates()
        assert s.runs.main.sim.k == k  # peeking does not advance the run
        assert s.frame().barrier_steps == (k,)
        X, Y, ok = c["x"], c["y"], c["cbf_ok"]
        assert X.shape[0] == len(ok) > 10
        assert X.shape[1] == s.runs.main.sim.planner.params.horizon + 1
        assert 0 <= c["chosen"] < len(ok)
        snap = s.runs.field()
        gamma = s.runs.main.sim.planner.params.gamma
        H = bilinear(snap.barrier, snap.grid, X, Y)
        margin = (H[:, 1:] - (1.0 - gamma) * H[:, :-1]).min(axis=1)
        assert np.allclose(margin, c["cbf_margin"], atol=1e-6)
        clear = np.abs(margin) > 1e-4
        assert (ok[clear] == (margin[clear] >= 0)).all()
        assert ok.any() and (~ok).sum() == bad
    finally:
        s.close()


def test_field_snapshot_has_the_grid_shape(session):
    f = session.runs.field()
    assert f.barrier.shape == session.world.scenario.map.shape
    assert f.arrival_time.shape == session.world.scenario.map.shape


def test_session_cost_is_bounded():
    sc = load_scenario("convergence")
    big = sc.with_changes(map={"width": 400.0, "height": 400.0, "resolution": 0.5})
    with pytest.raises(ScenarioError) as exc:
        Session(big)
    assert "map" in exc.value.errors[0]
    s = Session(sc, SessionLimits(max_runs=2))
    with pytest.raises(ParamError):
        s.runs.set_compare(["mpc-fmcbf", "a", "b"])
    s.close()


def test_sessions_are_independent_and_bounded():
    mgr = SessionManager(load_scenario("convergence"), max_sessions=2)
    a, b = mgr.create(), mgr.create()
    assert a.id != b.id
    a.world.add_obstacle({"kind": "circle", "center": [50, 50], "radius": 3.0})
    assert len(a.world.scenario.obstacles) == len(b.world.scenario.obstacles) + 1
    a.runs.step_once()
    assert b.runs.main.sim.k == 0
    with pytest.raises(SessionLimitError):
        mgr.create()
    mgr.close(a.id)
    mgr.create()
    mgr.stop()
    assert mgr.list() == []


def test_idle_sessions_are_closed():
    mgr = SessionManager(load_scenario("convergence"), idle_timeout_s=10.0)
    a, b = mgr.create(), mgr.create()
    b.last_active = a.last_active + 5.0  # b was used 5 s after a
    closed = mgr.close_idle(now=a.last_active + 10.5)
    assert closed == [a.id] and a.closed
    assert mgr.list() == [b] and not b.closed
    assert mgr.close_idle(now=a.last_active + 15.5) == [b.id]
    mgr.stop()


def test_new_world_and_bundled_load(session):
    session.world.new_world(50.0, 40.0, 0.5)
    assert session.world.scenario.obstacles == [] and session.world.scenario.map.width == 50.0
    session.world.load_bundled("narrow-waterway")
    assert session.world.scenario.name == "narrow-waterway"
    assert session.world.undo() and session.world.scenario.name == "new-world"
    assert math.isfinite(session.frame().readouts["distance_to_goal"])


def test_load_bundled_takes_names_only_never_paths(session):
    for name in ("pyproject.toml", "../README.md", "/etc/hostname"):
        with pytest.raises(ScenarioError) as exc:
            session.world.load_bundled(name)
        assert "not a bundled scenario" in exc.value.errors[0]
    assert session.world.scenario.name == "moving-obstacles"
    session.world.load_bundled("coastal")
    assert session.world.scenario.name == "coastal"


def test_a_finished_live_run_equals_the_cli_run_of_the_saved_world(session):
    """Drawn in the browser, run to the end: the table row equals `auv-sandbox run` on the
    saved file (same metrics), and the run is not marked as edited."""
    from planner.sim.simulation import run

    session.world.add_obstacle({"kind": "circle", "center": [60.0, 40.0], "radius": 3.0})
    session.runs.set_params({"horizon": 15})
    session.runs.set_compare(["mpc-dc"])
    for _ in range(3000):
        if all(r.over for r in session.runs.runs):
            break
        session.runs.step_once()
    saved = loads_scenario(session.world.dumps())
    for row in session.runs.metrics_table():
        assert row["edited"] is False
        cli = run(saved, row["planner"] if row["planner"] != saved.planner.name else None
                  ).metrics.to_dict()
        assert row["status"] == cli["status"]
        assert row["min_clearance"] == pytest.approx(cli["min_clearance"], abs=1e-4)
        assert row["path_length"] == pytest.approx(cli["path_length"], abs=1e-4)
        assert row["t"] == pytest.approx(cli["travel_time"], abs=1e-4)


def test_an_edit_mid_run_marks_the_run(session):
    session.runs.step_once()
    session.world.add_obstacle({"kind": "circle", "center": [60.0, 40.0], "radius": 3.0})
    assert session.runs.metrics_table()[0]["edited"] is True
    session.runs.reset()
    assert session.runs.metrics_table()[0]["edited"] is False


def test_an_edited_world_is_saved_under_a_new_name(session):
    session.world.move_obstacle(0, 1.0, 0.0)
    sc = loads_scenario(session.world.dumps())
    assert sc.name == "moving-obstacles-edited"
    assert "Edited in the live sandbox from 'moving-obstacles'" in sc.description
    session.world.move_obstacle(0, 1.0, 0.0)
    assert loads_scenario(session.world.dumps()).name == "moving-obstacles-edited"


def test_world_edits_are_pure_functions():
    from server.session import world_edit as we

    sc = load_scenario("moving-obstacles")
    before = sc.model_dump(mode="json")
    moved = we.move_obstacle(sc, 0, 2.0, 0.0)
    assert sc.model_dump(mode="json") == before  # the input is unchanged
    assert moved.obstacles[0].center == (27.0, 35.0)
    assert we.describe(sc, 0) == "circle at (25.0, 35.0)"
    with pytest.raises(ScenarioError) as exc:
        we.remove_obstacle(sc, 99)
    assert exc.value.errors == ["obstacles[99]: no such obstacle"]
    assert we.paint(sc, [(10.0, 95.0)], 1.0, erase=True) is None


def test_limits_come_from_the_server_settings():
    from server.settings import Settings

    lim = SessionLimits.from_settings(Settings(max_grid_cells=1000, max_obstacles=3))
    assert (lim.max_grid_nodes, lim.max_obstacles) == (1000, 3)
    with pytest.raises(ScenarioError) as exc:
        Session(load_scenario("moving-obstacles"), lim)
    assert exc.value.errors[0].startswith("map: a 201 x 201 grid")


def test_the_coast_form_loads_import_coast_s_world(session, monkeypatch):
    """The World tab's coast form calls planner.worlds.coast.import_coast(bbox, size);
    its refusal names the input (world kept)."""
    import sys
    import types

    calls = []

    def import_coast(bbox, size=100.0, progress=None, **kw):
        calls.append((bbox, size))
        if bbox == "bad":
            raise ValueError("bbox: expected four numbers")
        if progress:
            progress("sampling")
        return load_scenario("convergence")

    fake = types.ModuleType("planner.worlds.coast")
    fake.import_coast = import_coast
    monkeypatch.setitem(sys.modules, "planner.worlds.coast", fake)
    msgs = []
    sc = session.world.import_coast("15.2,43.8,15.21,43.81", 80.0, msgs.append)
    assert calls == [("15.2,43.8,15.21,43.81", 80.0)] and msgs == ["sampling"]
    assert session.world.scenario.name == sc.name == "convergence"
    with pytest.raises(ScenarioError) as exc:
        session.world.import_coast("bad", 80.0)
    assert exc.value.errors == ["coast: bbox: expected four numbers"]
    assert session.world.scenario.name == "convergence"


def test_a_render_frame_does_not_wait_out_a_long_planner_step(session):
    """A large map's field update holds the session for up to a second; the view's
    render loop asks with a short `wait` and draws on from its last frame meanwhile."""
    import threading

    held, release = threading.Event(), threading.Event()

    def long_step() -> None:
        with session._lock:  # what a planner step does while it runs
            held.set()
            release.wait(5.0)

    th = threading.Thread(target=long_step)
    th.start()
    try:
        assert held.wait(5.0)
        # the step is still holding the session (released only below): an answer at all
        # means the frame gave up instead of waiting the step out
        assert session.frame(wait=0.01) is None
    finally:
        release.set()
        th.join()
    fr = session.frame(wait=0.01)
    assert fr is not None and fr.main.k == session.runs.main.sim.k


def test_limits_name_their_setting_for_uploads_and_edits_and_spare_bundled_worlds():
    """A world bigger than AUV_MAX_GRID_CELLS is refused from an upload with the
    setting's name; a bundled world opens whatever the limit (as archipelago-500m's
    1,001 x 1,001 grid does under the default 250,000: tests/server/live/browser/
    test_large_world.py), and its edits are accepted as long as they do not grow the
    grid; obstacles past AUV_MAX_OBSTACLES are refused with that name."""
    from planner.contract.scenario import dumps_scenario

    lim = SessionLimits(max_grid_nodes=30_000, max_obstacles=12)
    s = Session(load_scenario("convergence"), lim, trusted=True)  # as serve's default world
    try:
        big = load_scenario("convergence").with_changes(
            map={"width": 400.0, "height": 400.0, "resolution": 0.5})
        with pytest.raises(ScenarioError) as exc:
            s.world.load_text(dumps_scenario(big))
        assert "AUV_MAX_GRID_CELLS" in exc.value.errors[0] and "801 x 801" in exc.value.errors[0]
        assert s.world.scenario.name == "convergence"
        s.world.load_bundled("narrow-waterway")  # 201 x 201 nodes: over this limit
        assert s.world.scenario.map.shape == (201, 201)
        st = s.world.scenario.start
        s.world.set_start(st.x + 5.0, st.y + 5.0)  # an edit of an accepted world
        assert s.world.scenario.start.x == st.x + 5.0
        for i in range(12 - len(s.world.scenario.obstacles)):
            s.world.add_obstacle({"kind": "circle", "center": [40.0 + 6 * i, 95.0],
                                  "radius": 1.0})
        with pytest.raises(ScenarioError) as exc:
            s.world.add_obstacle({"kind": "circle", "center": [10.0, 95.0], "radius": 1.0})
        assert "AUV_MAX_OBSTACLES" in exc.value.errors[0]
    finally:
        s.close()


def test_the_sessions_memory_is_bounded_with_a_message_naming_the_option():
    from server.session.manager import session_mb

    small = load_scenario("convergence")
    one = session_mb(small)
    mgr = SessionManager(small, max_sessions=40, memory_mb=2.4 * one)
    try:
        a, b = mgr.create(), mgr.create()
        with pytest.raises(SessionLimitError) as exc:
            mgr.create()
        assert "--live-memory-mb" in str(exc.value)
        with pytest.raises(ParamError) as exc:  # a compare run doubles a's fields
            a.runs.set_compare(["mpc-dc"])
        assert "--live-memory-mb" in str(exc.value)
        big = small.with_changes(map={"width": 150.0, "height": 150.0, "resolution": 0.5})
        with pytest.raises(ScenarioError) as exc:  # a larger world into a session
            b.world.load(big, trusted=True)
        assert "--live-memory-mb" in exc.value.errors[0]
        assert b.world.scenario.name == small.name
        mgr.close(a.id)
        b.runs.set_compare(["mpc-dc"])  # room again
    finally:
        mgr.stop()
