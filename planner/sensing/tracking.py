"""Tracked moving obstacles (`sensing.track_movers`): velocities estimated, not given.

Each sonar detection of a moving obstacle is a noisy position of its reference point
(a circle's centre, a polygon's centroid) with a covariance from the sonar's range and
bearing noise. Detections are associated to tracks by nearest neighbour (the predicted
track position nearest the detection, within a Mahalanobis gate); a detection no track
claims starts one. Each track runs a constant-velocity Kalman filter (filterpy) on the
state [x, vx, y, vy] with white-noise acceleration of `accel_sigma` m/s^2.

The planner gets each track as a `MovingObstacle` whose shape is the detected
obstacle's outline placed at the estimated position, moving at the estimated velocity,
plus its `Estimate` (time and 4 x 4 covariance), so the MPC can inflate the barrier by
the predicted position uncertainty over its horizon (`MPCParams.k_sigma`). A new
estimate is published to the planner only when it has moved away from the published
one by more than a tolerance, which bounds how often the planner re-marches the
moving terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import shapely.affinity

from planner.world.geometry import MovingObstacle

if TYPE_CHECKING:  # filterpy (and the scipy.stats it loads, ~0.9 s) on the first track only
    from filterpy.kalman import KalmanFilter


@dataclass(frozen=True)
class TrackerParams:
    """Settings of the mover tracker."""

    accel_sigma: float = 0.05
    """White-noise acceleration of the constant-velocity model, m/s^2."""
    velocity_sigma0: float = 1.0
    """Prior standard deviation of a new track's velocity, m/s (its mean is 0)."""
    gate: float = 4.0
    """Association gate, in Mahalanobis distance of the detection from the prediction."""
    max_coast: float = 3.0
    """A track without a detection for this many seconds is dropped."""
    publish_velocity: float = 0.02
    """Republish to the planner when the velocity estimate moved by this much, m/s."""
    publish_position: float = 0.1
    """... or the position estimate by this much from the published one's prediction, m."""
    warmup: float = 5.0
    """Seconds after a track's start before its velocity error counts in the metric."""


@dataclass(frozen=True, eq=False)
class Estimate:
    """A track's state covariance P (4 x 4, order x, vx, y, vy) at time t, seconds: the
    filter's current one, refreshed every step (a new object, the same `version`) while
    the published outline stays. `offset` (m) and `drift` (m/s) bound how far that
    outline's prediction is from the current estimate (under the publish thresholds)."""

    t: float
    P: np.ndarray
    q: float  # acceleration variance, (m/s^2)^2
    version: int
    offset: float = 0.0
    drift: float = 0.0

    def bias(self, tau: np.ndarray) -> np.ndarray:
        """How far (m) the published outline's prediction tau seconds after t may be from
        the current estimate's: offset + drift * tau."""
        return self.offset + self.drift * np.maximum(np.asarray(tau, float), 0.0)

    def position_sigma(self, tau: np.ndarray) -> np.ndarray:
        """Largest standard deviation (m) of the predicted position tau seconds after t."""
        tau = np.maximum(np.asarray(tau, float), 0.0)
        P = self.P
        i, j = (0, 2), (1, 3)  # position and velocity rows
        def blk(a, b):
            return np.array([[P[a[0], b[0]], P[a[0], b[1]]], [P[a[1], b[0]], P[a[1], b[1]]]])
        A, B, C = blk(i, i), blk(i, j) + blk(j, i), blk(j, j)
        noise = self.q * tau**3 / 3.0
        xx = A[0, 0] + tau * B[0, 0] + tau**2 * C[0, 0] + noise
        yy = A[1, 1] + tau * B[1, 1] + tau**2 * C[1, 1] + noise
        xy = A[0, 1] + tau * 0.5 * (B[0, 1] + B[1, 0]) + tau**2 * C[0, 1]
        half = 0.5 * (xx + yy)
        lam = half + np.sqrt(np.maximum(half**2 - (xx * yy - xy * xy), 0.0))
        return np.sqrt(np.maximum(lam, 0.0))


@dataclass(frozen=True)
class Detection:
    """One echo of a moving obstacle: the measured reference point z (m) at time t and
    its covariance R (2 x 2, m^2). `source` is the obstacle it came from (the outline
    the sonar sees; also the truth for the velocity-error metric)."""

    source: int
    t: float
    z: tuple[float, float]
    R: np.ndarray


def reference_point(m: MovingObstacle) -> tuple[float, float]:
    """The point of an obstacle a detection measures, in its t = 0 frame."""
    if m.circle is not None:
        return m.circle[0], m.circle[1]
    c = m.shape0.centroid
    return float(c.x), float(c.y)


@dataclass
class _Track:
    source: int
    kf: KalmanFilter
    t0: float
    t_last: float
    published: MovingObstacle | None = None
    pub_x: np.ndarray | None = None  # the published state [x, vx, y, vy] at pub_t
    pub_t: float = 0.0


@dataclass
class MoverTracker:
    """Tracks of the moving obstacles from their detections; `shapes` are the outlines
    the sonar sees (the scenario's movers, grown by the hull), by obstacle index."""

    shapes: dict[int, MovingObstacle]
    params: TrackerParams = field(default_factory=TrackerParams)
    t: float = 0.0
    _tracks: list[_Track] = field(default_factory=list)
    _version: int = 0

    def _predict_to(self, t: float) -> None:
        dt = t - self.t
        if dt > 0 and self._tracks:
            from filterpy.common import Q_discrete_white_noise

            F = _transition(dt)
            Q = Q_discrete_white_noise(2, dt, self.params.accel_sigma**2, block_size=2)
            for tr in self._tracks:
                tr.kf.predict(F=F, Q=Q)
        self.t = max(self.t, t)

    def update(self, t: float, detections: list[Detection]) -> None:
        """Predict every track to time t and fold in this step's detections."""
        p = self.params
        self._predict_to(t)
        free = list(range(len(self._tracks)))
        for det in detections:
            z = np.asarray(det.z, float)
            best, best_d = None, p.gate
            for k in free:
                kf = self._tracks[k].kf
                S = kf.H @ kf.P @ kf.H.T + det.R
                resid = z - (kf.H @ kf.x).ravel()
                d = float(np.sqrt(resid @ np.linalg.solve(S, resid)))
                if d < best_d:
                    best, best_d = k, d
            if best is None:
                self._tracks.append(self._start(det))
                continue
            free.remove(best)
            tr = self._tracks[best]
            tr.kf.update(z, R=det.R)
            tr.t_last = t
        self._tracks = [tr for tr in self._tracks if t - tr.t_last <= p.max_coast]

    def _start(self, det: Detection) -> _Track:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([det.z[0], 0.0, det.z[1], 0.0])
        v0 = self.params.velocity_sigma0**2
        kf.P = np.array([[det.R[0, 0], 0, det.R[0, 1], 0], [0, v0, 0, 0],
                         [det.R[1, 0], 0, det.R[1, 1], 0], [0, 0, 0, v0]], float)
        kf.H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
        kf.R = det.R
        return _Track(det.source, kf, det.t, det.t)

    def tracks(self) -> list[MovingObstacle]:
        """The tracks as the planner sees them (republished when they moved enough)."""
        p = self.params
        out = []
        for tr in self._tracks:
            x = np.asarray(tr.kf.x, float).ravel()
            if tr.published is not None:
                dt = self.t - tr.pub_t
                px, py = tr.pub_x[0] + tr.pub_x[1] * dt, tr.pub_x[2] + tr.pub_x[3] * dt
                offset = math.hypot(x[0] - px, x[2] - py)
                drift = math.hypot(x[1] - tr.pub_x[1], x[3] - tr.pub_x[3])
                if offset <= p.publish_position and drift <= p.publish_velocity:
                    # the outline stands; its uncertainty is the filter's now, not the
                    # publication's propagated since (which grew as tau^3 while the
                    # track kept being observed)
                    est = replace(tr.published.estimate, t=self.t,
                                  P=np.array(tr.kf.P, float), offset=offset, drift=drift)
                    out.append(replace(tr.published, estimate=est))
                    continue
            self._version += 1
            tr.published = self._as_obstacle(tr, x)
            tr.pub_x, tr.pub_t = x, self.t
            out.append(tr.published)
        return out

    def _as_obstacle(self, tr: _Track, x: np.ndarray) -> MovingObstacle:
        shape = self.shapes[tr.source]
        rx, ry = reference_point(shape)
        vx, vy = float(x[1]), float(x[3])
        # shape0 such that at time t the reference point is at the estimate
        dx, dy = x[0] - vx * self.t - rx, x[2] - vy * self.t - ry
        g = shapely.affinity.translate(shape.shape0, dx, dy)
        shapely.prepare(g)
        circ = None if shape.circle is None else (rx + dx, ry + dy, shape.circle[2])
        est = Estimate(self.t, np.array(tr.kf.P, float), self.params.accel_sigma**2,
                       self._version)
        return replace(shape, shape0=g, velocity=(vx, vy), circle=circ, estimate=est)

    def estimates(self) -> list[tuple[int, float, np.ndarray, np.ndarray]]:
        """Each track's obstacle index, the time (s) and its state [x, vx, y, vy] and
        covariance P (4 x 4) then, as copies; a read that changes nothing (for display)."""
        return [(tr.source, self.t, np.array(tr.kf.x, float).ravel(),
                 np.array(tr.kf.P, float)) for tr in self._tracks]

    def velocity_errors(self, truth: dict[int, tuple[float, float]]) -> list[float]:
        """|estimated - true velocity| (m/s) of each track older than the warm-up."""
        out = []
        for tr in self._tracks:
            if self.t - tr.t0 >= self.params.warmup - 1e-9 and tr.source in truth:
                x = np.asarray(tr.kf.x, float).ravel()
                v = truth[tr.source]
                out.append(math.hypot(x[1] - v[0], x[3] - v[1]))
        return out


def _transition(dt: float) -> np.ndarray:
    F = np.eye(4)
    F[0, 1] = F[2, 3] = dt
    return F
