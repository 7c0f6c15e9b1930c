"""What the vehicle knows in a 3D world (issue 22): the sonar with a vertical aperture.

`global` knows every obstacle node from the start. `local` reveals an obstacle node
(seabed, prism) once it lies within `sonar_range` of the vehicle and within the
`vertical_aperture`, the half-angle above and below the vehicle's horizontal plane
(pi/2, the default, is a sphere), at a scan (every `sonar_period` seconds; no
occlusion, as in 2D). The surface and the grid's bottom layer are known from the start:
a depth sensor tells the vehicle where the surface is, and `map.depth.bottom` is by the
contract the deepest the seabed goes (its layer is always seabed). A moving obstacle is
tracked from the first scan that finds a part of it in range and aperture (judged at its
footprint's nearest point, where the aperture's band is narrowest). Sonar noise and
estimated movers are 2D features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from planner.world.geometry3d import MovingPrism
from planner.world.grid3d import Raster3D


@dataclass
class KnownMap3D:
    """The known static obstacles: `occ` (nz, ny, nx), `version` bumped on change."""

    raster: Raster3D
    occ: np.ndarray
    version: int = 0


@njit(cache=True)
def _reveal(truth, known, nz, ny, nx, x0, y0, z0, res, dz, x, y, z, rng, slope, box):
    """Mark the blocked nodes of `truth` within range `rng` and the aperture
    (|dz| <= slope * horizontal distance; slope < 0: no limit) in `known` (both flat);
    only the nodes of `box` (iz0, iz1, iy0, iy1, ix0, ix1). Returns how many."""
    n = 0
    r2 = rng * rng
    s = ny * nx
    for iz in range(box[0], box[1] + 1):
        ddz = z0 + iz * dz - z
        for iy in range(box[2], box[3] + 1):
            ddy = y0 + iy * res - y
            row = iz * s + iy * nx
            for ix in range(box[4], box[5] + 1):
                k = row + ix
                if not truth[k] or known[k]:
                    continue
                ddx = x0 + ix * res - x
                rho2 = ddx * ddx + ddy * ddy
                if rho2 + ddz * ddz > r2:
                    continue
                if slope >= 0 and ddz * ddz > slope * slope * rho2:
                    continue
                known[k] = True
                n += 1
    return n


@dataclass
class Sonar3D:
    raster: Raster3D
    movers: list[MovingPrism]
    mode: str = "global"
    sonar_range: float = 30.0
    period: float = 1.0
    vertical_aperture: float = math.pi / 2
    known: KnownMap3D = field(init=False)
    tracked: list[MovingPrism] = field(init=False, default_factory=list)
    _next_scan: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        occ = self.raster.occ
        a = self.vertical_aperture
        self._slope = -1.0 if a >= math.pi / 2 - 1e-12 else math.tan(a)
        if self.mode == "global":
            self.known = KnownMap3D(self.raster, occ.copy())
            self.tracked = list(self.movers)
            return
        g = self.raster.grid
        known = np.zeros_like(occ)
        known[g.zs >= g.top - 1e-9] = occ[g.zs >= g.top - 1e-9]  # the surface
        known[0] = occ[0]  # the bottom layer: the seabed is never deeper
        self.known = KnownMap3D(self.raster, known)

    def in_view(self, dx, dy, dz) -> np.ndarray:
        """Whether offsets from the vehicle lie within range and aperture."""
        rho2 = np.asarray(dx) ** 2 + np.asarray(dy) ** 2
        ok = rho2 + np.asarray(dz) ** 2 <= self.sonar_range ** 2
        if self._slope >= 0:
            ok &= np.asarray(dz) ** 2 <= self._slope ** 2 * rho2
        return ok

    def reveal(self, occ: np.ndarray) -> None:
        """Mark the blocked nodes in `occ` known (an edited world keeps what was seen)."""
        if self.mode == "global" or not occ.any():
            return
        self.known = KnownMap3D(self.raster, self.known.occ | (occ & self.raster.occ),
                                self.known.version + 1)

    def scan(self, x: float, y: float, z: float, t: float, force: bool = False) -> bool:
        """Scan if one is due at time t; True when the known map or tracks changed."""
        if self.mode == "global" or (t < self._next_scan - 1e-9 and not force):
            return False
        self._next_scan = t + self.period
        g = self.raster.grid
        nz, ny, nx = g.shape
        rng = self.sonar_range
        box = []
        for v, o, sp, n in ((z, g.z0, g.dz, nz), (y, g.y0, g.res, ny), (x, g.x0, g.res, nx)):
            box += [max(int(math.floor((v - rng - o) / sp)), 0),
                    min(int(math.ceil((v + rng - o) / sp)), n - 1)]
        occ = self.known.occ.copy()  # a new array: older views stay valid
        n = _reveal(self.raster.occ.ravel(), occ.ravel(), nz, ny, nx, g.x0, g.y0, g.z0,
                    g.res, g.dz, x, y, z, rng, self._slope, np.array(box, np.int64))
        changed = n > 0
        if changed:
            self.known = KnownMap3D(self.raster, occ, self.known.version + 1)
        ids = {m.index for m in self.tracked}
        for m in self.movers:
            if m.index not in ids and self._sees(m, x, y, z, t):
                self.tracked.append(m)
                changed = True
        return changed

    def _sees(self, m: MovingPrism, x: float, y: float, z: float, t: float) -> bool:
        rho = max(float(m.plane.signed_distance(x, y, t)), 0.0)
        lo, hi = (float(v) for v in m.z_range(t))
        near = min(max(z, lo), hi)  # the prism's height nearest the vehicle's
        if self._slope >= 0:  # the aperture's band at the footprint's nearest point
            band = self._slope * rho
            if lo > z + band or hi < z - band:
                return False
        return math.hypot(rho, near - z) <= self.sonar_range
