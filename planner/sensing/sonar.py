"""What the vehicle knows at time t: the 360-degree sonar (method page, section 4).

`global` knows every obstacle from the start. `local` reveals an obstacle node once it
is within `sonar_range` of the vehicle at a scan (scans every `sonar_period` seconds;
no occlusion). A moving obstacle is tracked (shape and velocity, as the paper assumes)
from the first scan that finds any part of it within range.

With `sensing.noise` (local mode) a scan is a set of echoes instead: each obstacle node
within range echoes unless missed (`miss_rate`), at a position off by the range and
bearing errors (`range_sigma`, `bearing_sigma`); each free node echoes falsely with
`false_rate`. The known map is then the evidence map of those echoes
(planner/sensing/evidence.py), not the union of everything seen. `detect_movers` gives the
tracker (`sensing.track_movers`) its noisy echoes of the moving obstacles. All noise
comes from generators seeded by `simulation.seed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.sensing.evidence import EvidenceMap
from planner.sensing.tracking import Detection, reference_point
from planner.world.geometry import MovingObstacle
from planner.world.grid import Raster

# Named levels of `sensing.noise` (one place: the robustness study's settings and the
# live view's World tab presets): range and bearing errors (m, rad), miss and false rates.
NOISE_MODERATE = {"range_sigma": 0.2, "bearing_sigma": 0.01, "miss_rate": 0.05,
                  "false_rate": 0.001}
NOISE_HIGH = {"range_sigma": 0.5, "bearing_sigma": 0.03, "miss_rate": 0.15,
              "false_rate": 0.005}


@dataclass
class KnownMap:
    """The known static obstacles: `occ` (ny, nx) and a `version` bumped on change."""

    raster: Raster
    occ: np.ndarray
    version: int = 0


@dataclass
class Sonar:
    raster: Raster
    movers: list[MovingObstacle]
    mode: str = "global"
    sonar_range: float = 30.0
    period: float = 1.0
    noise: Any = None  # planner.contract.scenario.SonarNoise, or None: perfect detections
    seed: int = 0
    known: KnownMap = field(init=False)
    tracked: list[MovingObstacle] = field(init=False, default_factory=list)
    _next_scan: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self._mover_rng = np.random.default_rng([self.seed, 12, 2])
        self._map_rng = np.random.default_rng([self.seed, 12, 1])
        self.evidence = None
        self.last_echoes = np.zeros((0, 2))  # world (x, y) of the last noisy scan's echoes
        if self.noise is not None and self.mode == "local":
            self.evidence = EvidenceMap(self.raster.occ.shape)
        occ = self.raster.occ
        if self.mode == "global":
            self.known = KnownMap(self.raster, occ.copy())
            self.tracked = list(self.movers)
            self._hidden = np.zeros(0, np.intp)
        else:
            self.known = KnownMap(self.raster, np.zeros_like(occ))
            self._hidden = np.flatnonzero(occ)  # blocked nodes not yet seen
        g = self.raster.grid
        nx = g.shape[1]
        self._hx = g.x0 + g.res * (self._hidden % nx)
        self._hy = g.y0 + g.res * (self._hidden // nx)

    def _rows_in_range(self, y: float) -> tuple[int, int]:
        """The slice of `_hidden` (flat indices, ascending: row by row) on the rows that
        can lie within `sonar_range` of height y (one row of slack each side)."""
        g = self.raster.grid
        nx = g.shape[1]
        r0 = max(math.floor((y - self.sonar_range - g.y0) / g.res) - 1, 0)
        r1 = max(math.ceil((y + self.sonar_range - g.y0) / g.res) + 2, 0)
        lo, hi = np.searchsorted(self._hidden, (r0 * nx, r1 * nx))
        return int(lo), int(hi)

    def reveal(self, occ: np.ndarray) -> None:
        """Mark the blocked nodes in `occ` known (an edited world keeps what was seen)."""
        if self.mode == "global" or not occ.any():
            return
        if self.evidence is not None:
            lo = self.evidence.logodds
            lo[occ & self.raster.occ] = self.evidence.params.l_max
            self.known = KnownMap(self.raster, self.evidence.occupied(), self.known.version + 1)
            return
        new = self.known.occ | (occ & self.raster.occ)
        keep = ~new.ravel()[self._hidden]
        self._hidden, self._hx, self._hy = self._hidden[keep], self._hx[keep], self._hy[keep]
        self.known = KnownMap(self.raster, new, self.known.version + 1)

    def scan(self, x: float, y: float, t: float, force: bool = False) -> bool:
        """Scan if one is due at time t; True when the known map or tracks changed."""
        if self.mode == "global" or (t < self._next_scan - 1e-9 and not force):
            return False
        self._next_scan = t + self.period
        changed = False
        if self.evidence is not None:
            changed = self._noisy_scan(x, y)
        elif self._hidden.size:
            lo, hi = self._rows_in_range(y)  # the hidden nodes of the rows within range
            hx, hy = self._hx[lo:hi], self._hy[lo:hi]
            seen = (hx - x) ** 2 + (hy - y) ** 2 <= self.sonar_range**2
            if seen.any():
                occ = self.known.occ.copy()  # a new array: older views stay valid
                occ.ravel()[self._hidden[lo:hi][seen]] = True
                keep = np.ones(self._hidden.size, bool)
                keep[lo:hi] = ~seen
                self._hidden, self._hx, self._hy = (
                    self._hidden[keep], self._hx[keep], self._hy[keep]
                )
                self.known = KnownMap(self.raster, occ, self.known.version + 1)
                changed = True
        ids = {m.index for m in self.tracked}
        for m in self.movers:
            if m.index not in ids and m.signed_distance(x, y, t) <= self.sonar_range:
                self.tracked.append(m)
                changed = True
        return changed

    def _noisy_scan(self, x: float, y: float) -> bool:
        """One scan into the evidence map; True when the known map changed."""
        g, n, rng = self.raster.grid, self.noise, self._map_rng
        ny, nx = g.shape
        rad = self.sonar_range
        def span(c: float, origin: float, n: int) -> np.ndarray:
            lo, hi = (int(np.clip(np.floor((v - origin) / g.res), 0, n - 1))
                      for v in (c - rad, c + rad))
            return np.arange(lo, min(hi + 2, n))

        cols, rows = np.meshgrid(span(x, g.x0, nx), span(y, g.y0, ny))
        X, Y = g.x0 + g.res * cols, g.y0 + g.res * rows
        inr = (X - x) ** 2 + (Y - y) ** 2 <= rad**2
        idx = (rows * nx + cols)[inr]
        true = self.raster.occ.ravel()[idx]
        echo = idx[true]
        echo = echo[rng.random(echo.size) >= n.miss_rate]
        ex, ey = g.x0 + g.res * (echo % nx), g.y0 + g.res * (echo // nx)
        r = np.hypot(ex - x, ey - y) + n.range_sigma * rng.standard_normal(echo.size)
        b = np.arctan2(ey - y, ex - x) + n.bearing_sigma * rng.standard_normal(echo.size)
        hx = np.rint((x + r * np.cos(b) - g.x0) / g.res).astype(np.intp)
        hy = np.rint((y + r * np.sin(b) - g.y0) / g.res).astype(np.intp)
        ok = (hx >= 0) & (hx < nx) & (hy >= 0) & (hy < ny)
        free = idx[~true]
        false = free[rng.random(free.size) < n.false_rate]
        hits = np.concatenate([hy[ok] * nx + hx[ok], false])
        self.last_echoes = np.column_stack([g.x0 + g.res * (hits % nx),
                                            g.y0 + g.res * (hits // nx)])
        occ = self.evidence.update(idx, hits)
        if np.array_equal(occ, self.known.occ):
            return False
        self.known = KnownMap(self.raster, occ, self.known.version + 1)
        return True

    def detect_movers(self, x: float, y: float, t: float) -> list[Detection]:
        """This step's echoes of the moving obstacles in range (every one in `global`
        mode): each a noisy reference point with its covariance (`sensing.noise`: range
        and bearing errors, misses), for the tracker."""
        out = []
        n = self.noise
        for m in self.movers:
            if self.mode == "local" and m.signed_distance(x, y, t) > self.sonar_range:
                continue
            if n is not None and n.miss_rate > 0 and self._mover_rng.random() < n.miss_rate:
                continue
            rx, ry = reference_point(m)
            ox, oy = m.offset(t)
            px, py = rx + float(ox), ry + float(oy)
            rng_, brg = math.hypot(px - x, py - y), math.atan2(py - y, px - x)
            sr = n.range_sigma if n is not None else 0.0
            sb = n.bearing_sigma if n is not None else 0.0
            if sr > 0 or sb > 0:
                rng_ = max(rng_ + sr * self._mover_rng.standard_normal(), 0.0)
                brg = brg + sb * self._mover_rng.standard_normal()
            c, s_ = math.cos(brg), math.sin(brg)
            rot = np.array([[c, -s_], [s_, c]])
            floor = 1e-3**2  # keeps R invertible for a perfect sonar
            R = rot @ np.diag([sr**2 + floor, (rng_ * sb) ** 2 + floor]) @ rot.T
            out.append(Detection(m.index, t, (x + rng_ * c, y + rng_ * s_), R))
        return out
