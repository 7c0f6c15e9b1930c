"""A full class degrades gracefully: the tabs share a budget of batches a second, and
the render loops back off while a playing run falls behind real time."""

from __future__ import annotations

import time
import types

import pytest

from server.live.pacing import BATCHES_PER_S, UPDATE_S, RenderBudget


def _live(views: int, lag: float = 0.0, playing: bool = True):
    runs = types.SimpleNamespace(lag_s=lag, playing=playing)
    mgr = types.SimpleNamespace(list=lambda: [types.SimpleNamespace(runs=runs)])
    return types.SimpleNamespace(views=dict.fromkeys(range(views)), fps=12.5, manager=mgr), runs


def test_a_few_tabs_get_the_servers_fps_and_a_class_shares_the_budget():
    live, _ = _live(3)
    b = RenderBudget(live)
    assert b.period() == pytest.approx(1 / 12.5)
    live.views = dict.fromkeys(range(30))
    assert b.period() == pytest.approx(30 / BATCHES_PER_S)  # 5 batches a second each


def test_a_run_behind_real_time_backs_the_render_loops_off_until_it_keeps_up():
    live, runs = _live(3, lag=0.2)
    clock = types.SimpleNamespace(t=100.0)
    b = RenderBudget(live, clock=lambda: clock.t)
    t = 100.0
    for _ in range(4):
        t += UPDATE_S
        b._update(t)
    clock.t = t
    assert b.backoff > 4.0
    slow = b.period()
    assert slow > 4 / 12.5
    runs.lag_s = 0.0  # it keeps up again: the period comes back
    for _ in range(40):
        t += UPDATE_S
        b._update(t)
    clock.t = t
    assert b.backoff == 1.0 and b.period() == pytest.approx(1 / 12.5)
    assert b.period() < slow
    runs.playing, runs.lag_s = False, 1.0  # a paused session's lag does not count
    t += UPDATE_S
    b._update(t)
    assert b.backoff == 1.0


def test_a_changing_field_image_is_redrawn_less_often_in_a_full_class():
    live, runs = _live(1)
    b = RenderBudget(live)
    assert b.field_period(0.25) == 0.25  # one tab: the field layer's own rate limit
    live.views = dict.fromkeys(range(30))
    assert b.field_period(0.25) == pytest.approx(3 * 30 / BATCHES_PER_S)  # every 3rd batch
    b.backoff = 2.0  # the runs fell behind: the field slows down with the batches
    assert b.field_period(0.25) == pytest.approx(2 * 3 * 30 / BATCHES_PER_S)


def test_the_field_layer_keeps_to_the_period_it_is_given():
    from planner.contract.scenario import load_scenario
    from server.live.layers import ViewState
    from server.live.layers.field import FieldLayer
    from server.session.session import Session
    from tests.server.live.test_field_layer import _Scene

    s = Session(load_scenario("moving-obstacles"))
    try:
        period = {"s": 3600.0}
        layer = FieldLayer(_Scene(), ViewState(), None, lambda k, vr: None,
                           period=lambda floor: max(floor, period["s"]))
        s.runs.step_once()
        assert layer.update(s.frame(field=True))  # the first image: at once
        for _ in range(3):  # the moving obstacle's barrier changes each step
            s.runs.step_once()
        assert not layer.wants_field(s.frame()) and not layer.update(s.frame(field=True))
        period["s"] = 0.0  # the period has passed (and the layer's own floor): drawn again
        time.sleep(0.3)
        assert layer.wants_field(s.frame()) and layer.update(s.frame(field=True))
    finally:
        s.close()
