"""The contract's depth section (docs/scenario-format.md, "Depth"): the vertical extent
of a 3D world (`map.depth`) and its seabed. A file without `map.depth` is a 2D world.

z is height above the map's datum, up positive: the surface is `map.depth.top`, the
water lies below it down to the seabed, and the seabed never lies below
`map.depth.bottom` (deeper values are the bottom). The kinds' shapes are documented in
docs/depth.md; planner/world/seabed.py builds them.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field, field_validator, model_serializer, model_validator

from planner.contract.base import MAX_COORD, Coord, Length, Point
from planner.contract.base import Model as _Model

MAX_SEABED_SAMPLES = 4_000_000
MAX_CANYON_POINTS = 1_000


class DepthModel(_Model):
    """A model with optional fields that a file written before them does not have
    (`_absent_fields`: a 3D world's, and later additions such as `vehicle.thrust_max`):
    None there means absent, and an absent one is left out of the dump, so a 2D file
    saves as before."""

    _absent_fields: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _drop_absent_depth(self, handler: Any) -> Any:
        data = handler(self)
        if isinstance(data, dict):
            for k in self._absent_fields:
                if k in data and data[k] is None:
                    del data[k]
        return data


Height = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD, strict=True,
                                description="Height above the datum, m (up positive).")]
Speed = Annotated[float, Field(ge=-1e3, le=1e3, strict=True)]
Velocity = Annotated[tuple[Speed, ...], Field(
    min_length=2, max_length=3, strict=False,
    description="[vx, vy] or, in a 3D world, [vx, vy, vz] in m/s (vz up positive).")]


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


def _depth_only_fields(sc: Any) -> list[str]:
    """The fields set that only a 3D world may have."""
    out = []
    if sc.seabed is not None:
        out.append("seabed")
    for label in ("start", "goal"):
        if getattr(sc, label).z is not None:
            out.append(f"{label}.z")
    for i, o in enumerate(sc.obstacles):
        for k in ("z_min", "z_max"):
            if getattr(o, k, None) is not None:
                out.append(f"obstacles[{i}].{k}")
        v = getattr(o, "velocity", None)
        if v is not None and len(v) > 2:
            out.append(f"obstacles[{i}].velocity")
    if sc.sensing.vertical_aperture is not None:
        out.append("sensing.vertical_aperture")
    for k in ("w_max", "w_rate"):
        if getattr(sc.vehicle, k) is not None:
            out.append(f"vehicle.{k}")
    cur = sc.environment.current
    if cur is not None and cur.kind == "uniform" and len(cur.velocity) > 2:
        out.append("environment.current.velocity")
    return out


def check_world(sc: Any) -> None:
    """The depth section's rules on a whole scenario (planner/contract/scenario.py calls
    it from its placement check): in a 2D world none of the depth fields; in a 3D world
    start and goal with a height in the water (between the seabed and the surface,
    outside every obstacle), sound vertical extents, and no 2D-only sensing. Raises
    ValueError naming the field."""
    if sc.map.depth is None:
        extra = _depth_only_fields(sc)
        if extra:
            raise ValueError(f"{extra[0]}: only a 3D world has it (set map.depth)")
        return
    d = sc.map.depth
    for i, o in enumerate(sc.obstacles):
        lo, hi = getattr(o, "z_min", None), getattr(o, "z_max", None)
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(f"obstacles[{i}].z_min: must lie below z_max ({lo} >= {hi})")
        v = getattr(o, "velocity", None)
        if v is not None and len(v) > 2 and v[2] != 0 and (lo is None or hi is None):
            raise ValueError(f"obstacles[{i}].velocity: a vertical component needs the "
                             "obstacle's z_min and z_max (a full-height obstacle moves "
                             "horizontally)")
    if sc.sensing.noise is not None:
        raise ValueError("sensing.noise: not in a 3D world (the noisy sonar is 2D)")
    if sc.sensing.track_movers:
        raise ValueError("sensing.track_movers: not in a 3D world (the tracker is 2D)")
    from planner.world.geometry3d import build_geometry3d, moving_prisms
    from planner.world.seabed import cached_seabed

    try:
        seabed = cached_seabed(sc.seabed, sc.map.width, sc.map.height, d.bottom, d.top)
    except ValueError as exc:
        raise ValueError(f"seabed.{exc}") from None
    geo = build_geometry3d(sc.obstacles, seabed, d.top)
    movers = moving_prisms(sc)
    hull = sc.vehicle.radius
    for label in ("start", "goal"):
        p = getattr(sc, label)
        if p.z is None:
            raise ValueError(f"{label}.z: required in a 3D world (the height, m, up "
                             "positive)")
        if not d.bottom <= p.z <= d.top:
            raise ValueError(f"{label}.z: {p.z} lies outside the depth "
                             f"[{d.bottom}, {d.top}] m")
        hit = geo.hit_index(p.x, p.y, p.z)
        if hit is None:
            for m in movers:
                if float(m.signed_distance(p.x, p.y, p.z, 0.0)) < 0:
                    hit = m.index
        if hit is not None:
            what = hit if isinstance(hit, str) else f"obstacles[{hit}]"
            raise ValueError(f"{label}.z: lies inside {what}")
        if label == "start" and hull > 0:
            clear = float(geo.signed_distance(p.x, p.y, p.z))
            for m in movers:
                clear = min(clear, float(m.signed_distance(p.x, p.y, p.z, 0.0)))
            if clear < hull:
                raise ValueError(f"start: the hull (vehicle.radius {hull} m) overlaps an "
                                 "obstacle, the seabed or the surface")

