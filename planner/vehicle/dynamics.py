"""The vehicle: planar kinematics for planning, the dynamics of Table 2 for simulation,
and a PID velocity tracker that turns the planner's reference into thrust.

State eta = [x, y, psi] (m, m, rad); body velocity v = [u, 0, r] (m/s, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


def rollout(
    x: float, y: float, psi: float, u: np.ndarray, r: np.ndarray, dt: float, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler kinematics for constant (u, r) per candidate: arrays (n, steps + 1).

    Column 0 is the present pose; x_{i+1} = x_i + u cos(psi_i) dt, psi_{i+1} = psi_i + r dt.
    """
    u = np.asarray(u, float)[:, None]
    r = np.asarray(r, float)[:, None]
    i = np.arange(steps + 1)[None, :]
    psi_i = psi + r * dt * i
    step_x = u * np.cos(psi_i[:, :-1]) * dt
    step_y = u * np.sin(psi_i[:, :-1]) * dt
    n = u.shape[0]
    X = np.empty((n, steps + 1))
    Y = np.empty((n, steps + 1))
    X[:, 0] = x
    Y[:, 0] = y
    np.cumsum(step_x, axis=1, out=X[:, 1:])
    np.cumsum(step_y, axis=1, out=Y[:, 1:])
    X[:, 1:] += x
    Y[:, 1:] += y
    return X, Y, np.broadcast_to(psi_i, (n, steps + 1))


@dataclass(frozen=True)
class Dynamics:
    """Surge and yaw dynamics of paper eq. 4 with Table 2's parameters (added mass adds)."""

    m: float = 17.6
    """Mass, kg."""
    Iz: float = 0.55
    """Yaw moment of inertia, kg m^2."""
    Xu_dot: float = 0.43
    """Added mass in surge, kg."""
    Nr_dot: float = 0.45
    """Added inertia in yaw, kg m^2."""
    Xu: float = 1.65
    """Linear surge damping, N s/m."""
    Xuu: float = 7.44
    """Quadratic surge damping, N s^2/m^2."""
    Nr: float = 0.15
    """Linear yaw damping, N m s/rad."""
    Nrr: float = 3.32
    """Quadratic yaw damping, N m s^2/rad^2."""
    fx_min: float = -20.0
    """Thrust limits, N."""
    fx_max: float = 50.0
    tz_max: float = 2.0
    """Yaw torque limit, N m."""

    def with_model_error(self, mass: float = 1.0, damping: float = 1.0) -> Dynamics:
        """This model with its inertia terms (m, Iz, Xu_dot, Nr_dot) scaled by `mass` and
        its damping terms (Xu, Xuu, Nr, Nrr) by `damping`; thrust limits unchanged."""
        return replace(self, m=self.m * mass, Iz=self.Iz * mass, Xu_dot=self.Xu_dot * mass,
                       Nr_dot=self.Nr_dot * mass, Xu=self.Xu * damping, Xuu=self.Xuu * damping,
                       Nr=self.Nr * damping, Nrr=self.Nrr * damping)

    def surge_drag(self, u: float) -> float:
        return (self.Xu + self.Xuu * abs(u)) * u

    def yaw_drag(self, r: float) -> float:
        return (self.Nr + self.Nrr * abs(r)) * r


@dataclass
class VelocityTracker:
    """PI velocity tracking with damping feed-forward and anti-windup (per axis).

    Fx = drag(u_ref) + kp (u_ref - u) + ki integral, with drag(u) = (Xu + Xuu |u|) u of
    the model it is given (the nominal Table 2 model; `simulation.model_error` changes
    only the plant), so the feed-forward cancels the damping exactly only without model
    error; the integral then absorbs the difference. Likewise for Tz with the yaw drag."""

    dyn: Dynamics
    kp_u: float = 80.0
    ki_u: float = 20.0
    kp_r: float = 8.0
    ki_r: float = 4.0
    iu: float = 0.0
    ir: float = 0.0

    def __call__(
        self, u_ref: float, r_ref: float, u: float, r: float, dt: float
    ) -> tuple[float, float]:
        d = self.dyn
        eu, er = u_ref - u, r_ref - r
        fx = d.surge_drag(u_ref) + self.kp_u * eu + self.ki_u * self.iu
        tz = d.yaw_drag(r_ref) + self.kp_r * er + self.ki_r * self.ir
        fx_c = min(max(fx, d.fx_min), d.fx_max)
        tz_c = min(max(tz, -d.tz_max), d.tz_max)
        if fx_c == fx:  # integrate only while unsaturated (anti-windup)
            self.iu += eu * dt
        if tz_c == tz:
            self.ir += er * dt
        return fx_c, tz_c


@dataclass
class VehicleState:
    x: float
    y: float
    psi: float
    u: float = 0.0
    r: float = 0.0


def integrate(
    s: VehicleState, fx: float, tz: float, dyn: Dynamics, dt: float
) -> VehicleState:
    """One semi-implicit Euler step of the dynamics, then the kinematics."""
    u = s.u + dt * (fx - dyn.surge_drag(s.u)) / (dyn.m + dyn.Xu_dot)
    r = s.r + dt * (tz - dyn.yaw_drag(s.r)) / (dyn.Iz + dyn.Nr_dot)
    psi = s.psi + r * dt
    return VehicleState(
        s.x + u * math.cos(s.psi) * dt, s.y + u * math.sin(s.psi) * dt, psi, u, r
    )
