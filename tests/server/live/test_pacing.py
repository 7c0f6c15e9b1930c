"""A full class degrades gracefully: the tabs share a budget of batches a second, and
the render loops back off while a playing run falls behind real time."""

from __future__ import annotations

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
