"""The progress bound (`RunTask.stall_s`, planner/sim/run.py `StallWatch`): a run whose T_C at
the pose stops falling ends early as `stalled`, counted as not reached; a run that
progresses is untouched."""

from __future__ import annotations

import pytest

from planner.contract.scenario import dumps_scenario
from planner.sim.run import STALL_PROGRESS_S, RunTask, StallWatch, deterministic, run_to_end
from tests.helpers.worlds import small


def _gap_world(gap: float = 1.0):
    """A wall across the map with one `gap`-metre opening between start and goal."""
    a, b = 20 - gap / 2, 20 + gap / 2
    walls = [{"kind": "polygon", "points": [[0, 19], [a, 19], [a, 21], [0, 21]]},
             {"kind": "polygon", "points": [[b, 19], [40, 19], [40, 21], [b, 21]]}]
    return small(walls, start=(20.0, 4.0), goal=(20.0, 34.0), max_time=120.0)


def test_a_stalled_run_ends_early_with_the_status_in_the_row():
    # MPC-DC's 4 m tiles overhang the 1 m gap: it stops in front of the wall and, without
    # the bound, spends the whole max_time (status timeout)
    text = dumps_scenario(_gap_world())
    bare = run_to_end(RunTask(text, "mpc-dc", {"tile": 4.0}))
    assert bare["status"] == "timeout" and bare["travel_time"] == pytest.approx(120.0)
    row = run_to_end(RunTask(text, "mpc-dc", {"tile": 4.0}, stall_s=10.0))
    assert row["status"] == "stalled"
    assert not row["reached"] and not row["collided"]
    # it stopped within 10 s (+ one step) of its last progress, far short of max_time
    assert row["travel_time"] < 60.0
    assert row["steps"] < bare["steps"] / 2


def test_a_run_that_progresses_is_not_stalled_and_its_row_is_unchanged():
    text = dumps_scenario(_gap_world(2.0))
    bare = run_to_end(RunTask(text, "mpc-fmcbf"))
    watched = run_to_end(RunTask(text, "mpc-fmcbf", stall_s=10.0))
    assert bare["status"] == watched["status"] == "reached"
    assert deterministic(bare) == deterministic(watched)


def test_the_watch_counts_simulated_time_since_the_last_progress():
    w = StallWatch(5.0)
    assert not w.stalled(0.0, 50.0, True)
    assert not w.stalled(4.0, 50.0 - STALL_PROGRESS_S / 2, False)  # too little to count
    assert w.stalled(5.0, 49.8, False)  # 5 s without a fall of STALL_PROGRESS_S
    w = StallWatch(5.0)
    w.stalled(0.0, 50.0, True)
    assert not w.stalled(4.0, 48.0, False)  # progress: the clock restarts at 4 s
    assert not w.stalled(8.0, 48.0, False)
    # the sonar reveals a wall: T_C rises on a field update, a new reference at 8.5 s
    assert not w.stalled(8.5, 70.0, True)
    assert not w.stalled(13.0, 70.0, False)
    assert w.stalled(13.5, 70.0, False)
    assert not StallWatch(5.0).stalled(100.0, float("nan"), False)  # no t_c: not watched
    with pytest.raises(ValueError, match="stall_s"):
        StallWatch(0.0)
