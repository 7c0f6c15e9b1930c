"""The heave model (issue 22): the commanded vertical speed's limit and rate limit, the
first-order response, the drift with the current's vertical part."""

import numpy as np
import pytest

from planner.vehicle.heave import Heave, HeaveState, heave_steps


def test_the_commanded_speed_is_rate_limited_and_saturated():
    hv = Heave(w_max=0.5, w_rate=0.5, tau=0.25)
    s, zs, ws = heave_steps(HeaveState(-10.0), 2.0, 200, 0.01, hv)
    assert s.w_c == pytest.approx(0.5)  # clipped at w_max, reached after 1 s
    assert np.all(np.diff(ws) >= -1e-15) and ws.max() <= 0.5 + 1e-12
    _, _, ws1 = heave_steps(HeaveState(-10.0), 2.0, 50, 0.01, hv)
    assert ws1[-1] < 0.25  # after 0.5 s the command is at 0.25 m/s, the speed lags it
    assert s.w == pytest.approx(0.5, abs=5e-3) and s.z > -10.0 + 0.5 * (2.0 - 1.0 - 0.25) * 0.99


def test_the_response_is_first_order_and_the_current_drifts_the_depth():
    hv = Heave(w_max=1.0, w_rate=1e6, tau=0.5)  # a step command: w follows 1 - exp(-t/tau)
    s, _, ws = heave_steps(HeaveState(0.0), -0.4, 50, 0.01, hv)
    assert ws[-1] == pytest.approx(-0.4 * (1 - np.exp(-0.5 / 0.5)), rel=0.02)
    still, zs, _ = heave_steps(HeaveState(-5.0), 0.0, 100, 0.01, hv, cz=0.1)
    assert zs[-1] == pytest.approx(-5.0 + 0.1 * 1.0)
