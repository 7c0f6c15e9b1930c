"""The contract's depth section (docs/scenario-format.md, "Depth"): the vertical extent
of a 3D world (`map.depth`) and its seabed. A file without `map.depth` is a 2D world.

z is height above the map's datum, up positive: the surface is `map.depth.top`, the
water lies below it down to the seabed, and the seabed never lies below
`map.depth.bottom` (deeper values are the bottom). The kinds' shapes are documented in
docs/depth.md; planner/world/seabed.py builds them.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from planner.contract.base import MAX_COORD, Coord, Length, Point
from planner.contract.base import Model as _Model

MAX_SEABED_SAMPLES = 4_000_000
MAX_CANYON_POINTS = 1_000


class DepthSpec(_Model):
    bottom: Coord = Field(description="The grid's lowest height, m (below `top`).")
    top: Coord = Field(0.0, description="The surface's height, m.")
    resolution: float = Field(0.5, gt=0, le=MAX_COORD, strict=True,
                              description="Vertical grid cell, m.")

    @model_validator(mode="after")
    def _extent(self) -> DepthSpec:
        if not self.bottom < self.top:
            raise ValueError(f"bottom: must lie below top ({self.bottom} >= {self.top})")
        if self.top - self.bottom < self.resolution:
            raise ValueError(f"resolution: the depth {self.top - self.bottom} m is less than "
                             f"one cell ({self.resolution} m)")
        return self

    @property
    def layers(self) -> int:
        return int(round((self.top - self.bottom) / self.resolution)) + 1


class FlatSeabed(_Model):
    kind: Literal["flat"]
    z: Coord = Field(description="The seabed's height, m.")


class ShelfSeabed(_Model):
    kind: Literal["shelf"]
    z_shore: Coord = Field(description="Height at the shore side of the map, m.")
    z_far: Coord = Field(description="Height at the far side, m.")
    direction: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, strict=True,
                             description="Direction (rad, from +x) from the shore side to "
                             "the far side; the height falls linearly along it.")


class SeamountSeabed(_Model):
    kind: Literal["seamount"]
    base: Coord = Field(description="Height around the mount, m.")
    peak: Coord = Field(description="Height of its summit, m.")
    center: Point
    radius: Length = Field(description="Radius of its foot, m.")


class CanyonSeabed(_Model):
    kind: Literal["canyon"]
    floor: Coord = Field(description="Height along the canyon's axis, m.")
    rim: Coord = Field(description="Height beyond its walls, m.")
    points: list[Point] = Field(min_length=2, max_length=MAX_CANYON_POINTS,
                                description="The axis, [[x, y], ...], m.")
    width: Length = Field(description="Width from rim to rim, m.")

    @model_validator(mode="after")
    def _below_rim(self) -> CanyonSeabed:
        if not self.floor < self.rim:
            raise ValueError(f"floor: must lie below rim ({self.floor} >= {self.rim})")
        return self


class GridSeabed(_Model):
    """Heights on a regular lattice; rows[0] is the TOP row (as for `raster`); linear on
    the two triangles of each cell, the edge value beyond the lattice."""

    kind: Literal["grid"]
    origin: Point = (0.0, 0.0)
    cell: Length
    z: list[list[Coord]] = Field(min_length=2)

    @field_validator("z")
    @classmethod
    def _rows(cls, rows: list[list[float]]) -> list[list[float]]:
        width = len(rows[0])
        if width < 2:
            raise ValueError(f"row 0 has {width} samples; at least 2 are needed")
        for k, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(f"row {k} has {len(row)} samples, row 0 has {width}")
        if len(rows) * width > MAX_SEABED_SAMPLES:
            raise ValueError(f"more than {MAX_SEABED_SAMPLES} samples")
        return rows


Seabed = Annotated[FlatSeabed | ShelfSeabed | SeamountSeabed | CanyonSeabed | GridSeabed,
                   Field(discriminator="kind")]

SEABED_KINDS = ("flat", "shelf", "seamount", "canyon", "grid")
