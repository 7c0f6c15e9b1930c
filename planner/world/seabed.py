"""The seabed of a 3D world (`seabed` in the scenario, docs/depth.md): its true shape.

Every kind becomes one triangulated height lattice, the seabed's true geometry (as a
circle is a 64-gon in 2D): heights on a square lattice of `cell` metres, linear on the
two triangles of each cell (split along the diagonal from its lower-left to its
upper-right corner), the edge value beyond the lattice. The kinds:

- `flat`: z everywhere;
- `shelf`: the height falls linearly from `z_shore` to `z_far` along `direction`
  across the map (its extreme corners take the two heights);
- `seamount`: a smooth cone, a cosine bell of foot `radius` around `center`:
  z = base + (peak - base) (1 + cos(pi r / radius)) / 2 for r < radius, `base` beyond;
- `canyon`: a cosine trough along the polyline `points`, q the distance to it:
  z = floor + (rim - floor) (1 - cos(pi min(2 q / width, 1))) / 2;
- `grid`: the file's lattice (rows[0] the top row), itself.

The generated kinds are sampled at `CELL` metres (coarser on large maps: at most
`MAX_SIDE` samples a side); the lattice covers the map plus a margin of the water's
depth, so every distance a point in the water can have to the seabed is measured on
it. Heights below the grid's bottom (`map.depth.bottom`) are the bottom: the seabed is
never deeper. `signed_distance` is exact for this surface (planner/world/_seabed_kernel.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CELL = 0.25  # m: the generated kinds' lattice (the cosine bell's facets err < 1 mm)
MAX_SIDE = 2_000  # samples per lattice side at most (CELL grows on large maps)
MAX_LATTICE = 16_000_000  # samples of a padded `grid` seabed at most


@dataclass
class Seabed:
    """The triangulated lattice: heights Z (rows from the bottom: Z[j, i] at
    (ox + i cell, oy + j cell)), clamped at `bottom`."""

    Z: np.ndarray
    ox: float
    oy: float
    cell: float
    kind: str = "flat"
    _blocks: tuple | None = field(default=None, repr=False)

    def height(self, x, y) -> np.ndarray:
        """The seabed's height (m) at points (x, y) of any matching shape."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        from planner.world import _seabed_kernel as k

        return k.heights(self.Z, self.ox, self.oy, self.cell, np.ascontiguousarray(x).ravel(),
                         np.ascontiguousarray(y).ravel()).reshape(x.shape)

    def signed_distance(self, x, y, z, prev: np.ndarray | None = None) -> np.ndarray:
        """Exact distance (m) from points to the seabed's surface, negative below it.
        `prev` (x, y, z, distance) of a point measured before bounds the first point's
        search and is left at the last point (a path measured step by step)."""
        x, y, z = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, z)))
        from planner.world import _seabed_kernel as k

        if self._blocks is None:
            self._blocks = k.block_ranges(self.Z)
        flat = [np.ascontiguousarray(a).ravel() for a in (x, y, z)]
        if prev is None:
            prev = np.array([0.0, 0.0, 0.0, np.inf])  # no bound for the first point
        return k.signed_distances(self.Z, self.ox, self.oy, self.cell, *self._blocks,
                                  *flat, prev).reshape(x.shape)

    @property
    def shallowest(self) -> float:
        return float(self.Z.max())


def _lattice(width: float, height: float, margin: float) -> tuple[np.ndarray, np.ndarray,
                                                                   float, float]:
    """The generated kinds' sample points (X, Y) over the map plus `margin`, and the
    lattice's origin."""
    cell = max(CELL, (max(width, height) + 2 * margin) / (MAX_SIDE - 1))
    n_x = int(math.ceil((width + 2 * margin) / cell)) + 1
    n_y = int(math.ceil((height + 2 * margin) / cell)) + 1
    ox, oy = -margin, -margin
    X, Y = np.meshgrid(ox + cell * np.arange(n_x), oy + cell * np.arange(n_y))
    return X, Y, cell, ox


def _shelf(spec: Any, X: np.ndarray, Y: np.ndarray, width: float, height: float
           ) -> np.ndarray:
    c, s = math.cos(spec.direction), math.sin(spec.direction)
    corners = [x * c + y * s for x in (0.0, width) for y in (0.0, height)]
    lo, hi = min(corners), max(corners)
    frac = (X * c + Y * s - lo) / (hi - lo) if hi > lo else np.zeros_like(X)
    return spec.z_shore + (spec.z_far - spec.z_shore) * frac


def _seamount(spec: Any, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    r = np.hypot(X - spec.center[0], Y - spec.center[1])
    bell = 0.5 * (1.0 + np.cos(np.pi * np.minimum(r / spec.radius, 1.0)))
    return spec.base + (spec.peak - spec.base) * bell


def _canyon(spec: Any, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    import shapely

    line = shapely.linestrings(np.asarray(spec.points, float))
    q = shapely.distance(shapely.points(X.ravel(), Y.ravel()), line).reshape(X.shape)
    trough = 0.5 * (1.0 - np.cos(np.pi * np.minimum(2.0 * q / spec.width, 1.0)))
    return spec.floor + (spec.rim - spec.floor) * trough


def _grid(spec: Any, width: float, height: float, margin: float
          ) -> tuple[np.ndarray, float, float, float]:
    """The file's lattice (rows flipped: row 0 at the bottom), padded with its edge
    values out to the map plus `margin` (which is the clamped surface itself)."""
    Z = np.asarray(spec.z, float)[::-1]
    c = float(spec.cell)
    ox, oy = float(spec.origin[0]), float(spec.origin[1])
    left = max(0, int(math.ceil((ox + margin) / c)))
    below = max(0, int(math.ceil((oy + margin) / c)))
    right = max(0, int(math.ceil((width + margin - (ox + c * (Z.shape[1] - 1))) / c)))
    above = max(0, int(math.ceil((height + margin - (oy + c * (Z.shape[0] - 1))) / c)))
    size = (Z.shape[0] + below + above) * (Z.shape[1] + left + right)
    if size > MAX_LATTICE:
        raise ValueError(f"cell: the lattice padded to cover the map has {size:,} samples, "
                         f"more than {MAX_LATTICE:,}; use a coarser cell")
    Z = np.pad(Z, ((below, above), (left, right)), mode="edge")
    return Z, c, ox - left * c, oy - below * c


_CACHE: dict[tuple, Seabed] = {}
CACHE_SIZE = 8  # seabeds kept (a scenario is validated, then simulated: built once)


def cached_seabed(spec: Any | None, width: float, height: float, bottom: float, top: float
                  ) -> Seabed:
    """`build_seabed`, the last few kept (keyed on the spec's JSON and the extent). The
    lattice is shared: callers must not write to it."""
    import json

    dump = None if spec is None else spec.model_dump(mode="json") \
        if hasattr(spec, "model_dump") else vars(spec)
    key = (json.dumps(dump, sort_keys=True, default=str), width, height, bottom, top)
    hit = _CACHE.get(key)
    if hit is None:
        hit = build_seabed(spec, width, height, bottom, top)
        if len(_CACHE) >= CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = hit
    return hit


def build_seabed(spec: Any | None, width: float, height: float, bottom: float, top: float
                 ) -> Seabed:
    """The seabed of a `width` x `height` map whose water lies between `bottom` and
    `top` (`spec` None: flat at the bottom). Raises ValueError (the message names the
    field below `seabed`) on a lattice too large."""
    margin = (top - bottom) + 1.0  # no point of the water is farther from the seabed
    kind = "flat" if spec is None else spec.kind
    if kind == "grid":
        Z, cell, ox, oy = _grid(spec, width, height, margin)
    else:
        X, Y, cell, ox = _lattice(width, height, margin)
        oy = ox
        if spec is None:
            Z = np.full(X.shape, bottom)
        elif kind == "flat":
            Z = np.full(X.shape, float(spec.z))
        elif kind == "shelf":
            Z = _shelf(spec, X, Y, width, height)
        elif kind == "seamount":
            Z = _seamount(spec, X, Y)
        elif kind == "canyon":
            Z = _canyon(spec, X, Y)
        else:
            raise ValueError(f"kind: unknown seabed kind {kind!r}")
    Z = np.ascontiguousarray(np.maximum(Z, bottom))
    return Seabed(Z, float(ox), float(oy), float(cell), kind)
