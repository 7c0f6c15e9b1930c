"""A coastline with depth (`auv-sandbox import-coast --depth`, issue 22): the coastal
shelf model.

The seabed deepens with the distance from the shore: at a point d metres (of the map)
from the nearest land cell,

    z_seabed = top - min(top - bottom, shore_depth + slope d)

(`shore_depth` m of water at the shoreline, `slope` m of depth per m offshore, never
deeper than the map's bottom), sampled at the land raster's cell centres as a `grid`
seabed; the land stays the full-height raster obstacle it is in 2D. Start and goal take
the height halfway down their water column (rounded to 0.1 m) unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class ShelfDepth:
    """The 3D part of an imported coast: the depth of the map's bottom below the
    surface (m), the vertical grid cell, the shelf's shoreline depth and slope, and the
    heights of start and goal (None: halfway down their water column)."""

    bottom: float = 20.0
    resolution: float | None = None  # None: the map's horizontal resolution
    shore_depth: float = 2.0
    slope: float = 0.5
    start_z: float | None = None
    goal_z: float | None = None

    def check(self) -> str | None:
        """The first bad value as 'flag: problem', or None."""
        if not (math.isfinite(self.bottom) and 0 < self.bottom <= 10_000):
            return f"depth: must be in (0, 10000] m, got {self.bottom!r}"
        if self.resolution is not None and not (0 < self.resolution <= self.bottom):
            return f"depth-resolution: must be in (0, depth], got {self.resolution!r}"
        if not (math.isfinite(self.shore_depth) and 0 <= self.shore_depth <= self.bottom):
            return f"shore-depth: must be in [0, depth], got {self.shore_depth!r}"
        if not (math.isfinite(self.slope) and 0 < self.slope <= 100):
            return f"slope: must be in (0, 100], got {self.slope!r}"
        return None


def shelf_heights(land: np.ndarray, cell: float, depth: ShelfDepth, top: float = 0.0
                  ) -> np.ndarray:
    """The seabed's height at each raster cell's centre (rows as `land`: row 0 north)."""
    if land.any():
        d = ndimage.distance_transform_edt(~land, sampling=cell)
    else:
        d = np.full(land.shape, np.inf)
    return top - np.minimum(depth.bottom, depth.shore_depth + depth.slope * d)


def add_depth(data: dict[str, Any], land: np.ndarray, cell: float, depth: ShelfDepth,
              resolution: float) -> dict[str, Any]:
    """The 2D coast scenario `data` (a plain dict) made 3D: map.depth, the shelf seabed,
    start and goal heights."""
    top = 0.0
    z = shelf_heights(land, cell, depth, top)
    n = land.shape[0]
    out = dict(data)
    out["map"] = {**data["map"], "depth": {
        "bottom": top - depth.bottom, "top": top,
        "resolution": depth.resolution if depth.resolution is not None else resolution}}
    out["seabed"] = {"kind": "grid", "origin": [cell / 2, cell / 2], "cell": cell,
                     "z": [[round(float(v), 3) for v in row] for row in z]}

    def column(p: dict, given: float | None) -> dict:
        if given is not None:
            return {**p, "z": given}
        i = min(max(int(n - 1 - p["y"] // cell), 0), n - 1)
        j = min(max(int(p["x"] // cell), 0), n - 1)
        return {**p, "z": round((top + float(z[i, j])) / 2, 1)}

    out["start"] = column(data["start"], depth.start_z)
    out["goal"] = column(data["goal"], depth.goal_z)
    out["description"] = (data["description"] + f" With depth: a shelf {depth.shore_depth:g} "
                          f"m deep at the shore, {depth.slope:g} m deeper per m offshore, "
                          f"at most {depth.bottom:g} m.")
    out["metadata"] = {**data.get("metadata", {}), "shelf": {
        "shore_depth": depth.shore_depth, "slope": depth.slope, "bottom": depth.bottom}}
    return out
