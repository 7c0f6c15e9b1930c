"""The vehicle's heave (depth) in a 3D world (issue 22; method page, section 1, beside
Table 2): the planner commands a vertical speed w_ref (m/s, up positive) and plans on
kinematics (z' = w + cz); the plant follows it through

- the limits: the commanded speed w_c moves toward clip(w_ref, -w_max, w_max) at most
  `w_rate` m/s^2 (a rate limit), and
- a first-order response: w' = (w_c - w) / tau (tau = 0.25 s, about the surge loop's
  (m + Xu_dot) / kp_u = 0.23 s of Table 2's vehicle under its PI tracker),

then z' = w + cz (cz the current's vertical part), one semi-implicit Euler step per
simulation step as `vehicle.integrate` (the speed first, then the position). The heave
is decoupled from surge and yaw: the horizontal motion of a 3D run is the 2D plant's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

W_MAX = 0.5  # m/s
W_RATE = 0.5  # m/s^2
TAU = 0.25  # s


@dataclass(frozen=True)
class Heave:
    """The heave's limits and response (defaults: the method page's)."""

    w_max: float = W_MAX
    """Vertical speed limit, m/s."""
    w_rate: float = W_RATE
    """Rate limit of the commanded vertical speed, m/s^2."""
    tau: float = TAU
    """Time constant of the vertical speed's first-order response, s."""


@dataclass
class HeaveState:
    z: float
    w: float = 0.0
    w_c: float = 0.0  # the commanded speed after the rate limit


def heave_steps(s: HeaveState, w_ref: float, n: int, dt: float, heave: Heave,
                cz: float = 0.0) -> tuple[HeaveState, np.ndarray, np.ndarray]:
    """n simulation steps of dt seconds toward w_ref; returns the state after them and
    the heights and speeds at the start and after each step, (n + 1,) each."""
    z, w, wc = s.z, s.w, s.w_c
    target = min(max(w_ref, -heave.w_max), heave.w_max)
    step = heave.w_rate * dt
    zs, ws = np.empty(n + 1), np.empty(n + 1)
    zs[0], ws[0] = z, w
    for i in range(n):
        wc = wc + min(max(target - wc, -step), step)
        w = w + dt * (wc - w) / heave.tau
        z = z + (w + cz) * dt
        zs[i + 1], ws[i + 1] = z, w
    return HeaveState(z, w, wc), zs, ws
