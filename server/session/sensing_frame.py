"""What a run's noisy sonar and mover tracker hold, as the frozen `SensingFrame` the
live view draws (the last scan's echoes, the evidence map, the tracks beside the truth).

`SensingRecorder.frame(sim)` is called under the session's lock with every frame; it
copies the evidence map once per scan and the tracks once per planner step, so a frame
between two steps costs no copy. It only reads the simulation (the tracker's published
estimates, which the planner sees, are left alone).
"""

from __future__ import annotations

import numpy as np

from planner.sensing.tracking import reference_point
from planner.sim.simulation import Simulation
from server.session.frame import SensingFrame, TrackFrame


def predicted_cov(P: np.ndarray, dt: float, q: float) -> np.ndarray:
    """The 2 x 2 position covariance (m^2) of a constant-velocity state [x, vx, y, vy]
    with covariance P, `dt` s later under white-noise acceleration of variance q."""
    F = np.eye(4)
    F[0, 1] = F[2, 3] = dt
    Q1 = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    Q = np.zeros((4, 4))
    Q[:2, :2] = Q[2:, 2:] = Q1
    Pp = F @ P @ F.T + Q
    return Pp[np.ix_((0, 2), (0, 2))]


def tracks(sim: Simulation) -> tuple[TrackFrame, ...]:
    """The run's tracks at its time now: each estimate predicted from the tracker's last
    update to `sim.t`, beside its obstacle's true reference point and velocity, and its
    covariance at the end of the planner's horizon (what the k_sigma margin grows to)."""
    trk = sim.mover_tracker
    if trk is None:
        return ()
    truth = {m.index: m for m in sim.world.movers}
    q = trk.params.accel_sigma**2
    p = getattr(sim.planner, "params", None)
    horizon = float(getattr(p, "horizon", 0) * getattr(p, "dt", 0.0))
    out = []
    for src, t, x, P in trk.estimates():
        dt = max(sim.t - t, 0.0)
        m = truth.get(src)
        if m is None:
            continue
        rx, ry = reference_point(m)
        ox, oy = m.offset(sim.t)
        out.append(TrackFrame(src, float(x[0] + x[1] * dt), float(x[2] + x[3] * dt),
                              float(x[1]), float(x[3]), predicted_cov(P, dt, q),
                              rx + float(ox), ry + float(oy), *map(float, m.velocity),
                              horizon, predicted_cov(P, dt + horizon, q)))
    return tuple(out)


class SensingRecorder:
    """The `SensingFrame` of one run, rebuilt only when a scan or a step happened."""

    def __init__(self) -> None:
        self._sonar = None
        self._echoes: np.ndarray | None = None
        self._scan = 0
        self._evidence: np.ndarray | None = None
        self._key: tuple | None = None
        self._frame: SensingFrame | None = None

    def frame(self, sim: Simulation) -> SensingFrame | None:
        sonar = sim.sonar
        ev = getattr(sonar, "evidence", None)  # (a 3D sonar has none)
        if ev is None and sim.mover_tracker is None:
            return None
        if sonar is not self._sonar or sonar.last_echoes is not self._echoes:
            # a new scan (the sonar replaces last_echoes) or a new sonar (an edited world)
            self._sonar, self._echoes = sonar, sonar.last_echoes
            self._scan += 1
            self._evidence = None if ev is None else ev.logodds.astype(np.float32)
        key = (self._scan, sim.k, id(sim.mover_tracker))
        if key != self._key:
            self._key = key
            thr = ev.params.threshold if ev is not None else 0.0
            self._frame = SensingFrame(self._scan, self._echoes, self._evidence, thr,
                                       tracks(sim))
        return self._frame
