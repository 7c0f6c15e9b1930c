"""The live view on a lazy T_C (arrival_lazy): a frame carries T_C only when the field
layer shows it, so showing the barrier never pays for finishing the paused march."""

from __future__ import annotations

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from server.session.session import Session


@pytest.fixture
def lazy_session():
    sc = load_scenario("narrow-waterway")
    sc = sc.model_copy(update={"planner": sc.planner.model_copy(
        update={"params": {**sc.planner.params, "arrival_lazy": "on"}})})
    s = Session(sc)
    yield s
    s.close()


def test_barrier_frames_leave_the_paused_march_alone(lazy_session):
    s = lazy_session
    for _ in range(40):
        s.runs.step_once()
    inc = s.runs.main.sim.planner.fields.incremental_tc
    assert inc.lazy
    fr = s.frame(field=True, arrival=False)
    assert fr.field.arrival_time is None
    np.testing.assert_array_equal(fr.field.barrier, s.runs.main.sim.planner.barrier.h)
    assert inc._completed is None  # nothing was marched for the picture

    fr = s.frame(field=True)  # the T_C layer: the whole map, completed on a copy
    full = s.runs.main.sim.planner.arrival.complete().T
    np.testing.assert_array_equal(fr.field.arrival_time, full)
    assert np.isfinite(fr.field.arrival_time).all()
