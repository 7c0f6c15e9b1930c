"""Water currents (`environment.current`): the water's velocity (m/s) at any point.

The plant's body velocity (u, r) is relative to the water, so the vehicle's ground
velocity is its own plus the current at its position. Three kinds, all time-invariant:

- `uniform`: one velocity [vx, vy] everywhere.
- `vortex`: a Rankine vortex about `center` with circulation Gamma (m^2/s, positive
  counter-clockwise) and core radius a: tangential speed Gamma r / (2 pi a^2) inside
  the core (solid rotation), Gamma / (2 pi r) outside.
- `grid`: u and v samples on a regular grid (rows[0] the TOP row, as for `raster`),
  bilinear between samples and the edge value beyond them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner.world.grid import Grid
from planner.world.interp import bilinear


class Current(Protocol):
    def velocity(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vx, vy) in m/s at world points (x, y) of any matching shape."""
        ...


@dataclass(frozen=True)
class Uniform:
    vx: float
    vy: float

    def velocity(self, x, y):
        shape = np.broadcast(np.asarray(x), np.asarray(y)).shape
        return np.full(shape, self.vx), np.full(shape, self.vy)


@dataclass(frozen=True)
class Vortex:
    cx: float
    cy: float
    circulation: float
    core_radius: float

    def velocity(self, x, y):
        dx = np.asarray(x, float) - self.cx
        dy = np.asarray(y, float) - self.cy
        r2 = dx * dx + dy * dy
        a2 = self.core_radius**2
        # speed / r: solid rotation inside the core, 1 / r outside
        k = self.circulation / (2 * math.pi) / np.maximum(r2, a2)
        return -k * dy, k * dx


@dataclass(frozen=True)
class Sampled:
    """u, v on a node grid (ny, nx), row 0 at the bottom (the file's rows reversed)."""

    grid: Grid
    u: np.ndarray
    v: np.ndarray

    def velocity(self, x, y):
        if self.u.shape[0] == 1 or self.u.shape[1] == 1:  # one row or column: pad to 2
            u, v = _pad2(self.u), _pad2(self.v)
        else:
            u, v = self.u, self.v
        return bilinear(u, self.grid, x, y), bilinear(v, self.grid, x, y)


def _pad2(a: np.ndarray) -> np.ndarray:
    return np.repeat(np.repeat(a, 2 if a.shape[0] == 1 else 1, 0), 2 if a.shape[1] == 1 else 1, 1)


def make_current(spec) -> Current | None:
    """The current of a scenario's `environment.current` (None: still water)."""
    if spec is None:
        return None
    if spec.kind == "uniform":
        return Uniform(*map(float, spec.velocity[:2]))  # (a 3D world's vz: the heave's)
    if spec.kind == "vortex":
        return Vortex(spec.center[0], spec.center[1], spec.circulation, spec.core_radius)
    u = np.asarray(spec.u, float)[::-1].copy()
    v = np.asarray(spec.v, float)[::-1].copy()
    return Sampled(Grid(u.shape, spec.cell, spec.origin[0], spec.origin[1]), u, v)


def at(current: Current | None, x: float, y: float) -> tuple[float, float]:
    """The current at one point as plain floats ((0, 0) in still water)."""
    if current is None:
        return 0.0, 0.0
    vx, vy = current.velocity(np.asarray(x, float), np.asarray(y, float))
    return float(vx), float(vy)
