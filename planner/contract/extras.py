"""The contract's optional additions (docs/scenario-format.md, "Optional additions"):
currents, sonar noise, the hull and the plant's model error. Absent means exactly the
paper's setting; each is validated like the rest, a bad value refused with its field named.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from planner.contract.base import Length, Point
from planner.contract.base import Model as _Model
from planner.contract.depth import DepthModel

Bounded = Annotated[float, Field(ge=-100, le=100, strict=True)]


class SonarNoise(_Model):
    """Sonar noise (extension, "Optional additions"); all drawn from `simulation.seed`."""

    range_sigma: float = Field(0.0, ge=0, le=100.0, strict=True,
                               description="Range error std, m.")
    bearing_sigma: float = Field(0.0, ge=0, le=math.pi, strict=True,
                                 description="Bearing error std, rad.")
    miss_rate: float = Field(0.0, ge=0, le=1, strict=True,
                             description="Probability that an obstacle cell within range "
                             "is not detected in a scan.")
    false_rate: float = Field(0.0, ge=0, le=1, strict=True,
                              description="Probability that a free cell within range is "
                              "reported occupied in a scan.")


Velocity = Annotated[tuple[Bounded, ...], Field(min_length=2, max_length=3, strict=False)]
MAX_CURRENT_SAMPLES = 1_000_000


class UniformCurrent(_Model):
    kind: Literal["uniform"]
    velocity: Velocity = Field(description="Water velocity [vx, vy], m/s; in a 3D world "
                                "it may have a vertical part [vx, vy, vz].")


class VortexCurrent(_Model):
    """A Rankine vortex: solid rotation inside the core, 1 / r outside."""

    kind: Literal["vortex"]
    center: Point
    circulation: float = Field(ge=-1e4, le=1e4, strict=True,
                               description="m^2/s, positive counter-clockwise.")
    core_radius: Length

    @model_validator(mode="after")
    def _peak_speed(self) -> VortexCurrent:
        peak = abs(self.circulation) / (2 * math.pi * self.core_radius)  # at the core's edge
        if peak > 100:
            raise ValueError(f"core_radius: the vortex peaks at {peak:.3g} m/s at its core's "
                             "edge, more than 100 m/s; widen the core or lower circulation")
        return self


class GridCurrent(_Model):
    """Samples u, v on a regular grid; rows[0] is the TOP row (as for `raster`)."""

    kind: Literal["grid"]
    origin: Point = (0.0, 0.0)
    cell: Length
    u: list[list[Bounded]] = Field(min_length=1)
    v: list[list[Bounded]] = Field(min_length=1)

    @field_validator("u", "v")
    @classmethod
    def _rows(cls, rows: list[list[float]]) -> list[list[float]]:
        width = len(rows[0])
        if width == 0:
            raise ValueError("row 0 is empty")
        for k, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(f"row {k} has {len(row)} samples, row 0 has {width}")
        if len(rows) * width > MAX_CURRENT_SAMPLES:
            raise ValueError(f"more than {MAX_CURRENT_SAMPLES} samples")
        return rows

    @model_validator(mode="after")
    def _shape(self) -> GridCurrent:
        su, sv = (len(self.u), len(self.u[0])), (len(self.v), len(self.v[0]))
        if su != sv:
            raise ValueError(f"v has {sv[0]} x {sv[1]} samples but u has {su[0]} x {su[1]} "
                             "(rows x columns); they must match")
        return self


Current = Annotated[UniformCurrent | VortexCurrent | GridCurrent, Field(discriminator="kind")]


class Environment(_Model):
    current: Current | None = Field(None, description="Water current (extension); absent: "
                                    "still water.")


class VehicleSpec(DepthModel):
    _absent_fields = ("w_max", "w_rate", "thrust_max")
    radius: float = Field(0.0, ge=0, le=100.0, strict=True,
                          description="Hull radius, m (extension); 0 is the paper's point "
                          "vehicle.")
    thrust_max: float | None = Field(None, gt=0, le=1000.0, strict=True,
                                     description="Surge thrust cap, N (extension), of the "
                                     "plant and its tracker; absent: the simulator's 50 N "
                                     "(the paper gives no thrust limit).")
    w_max: float | None = Field(None, gt=0, le=10.0, strict=True,
                                description="A 3D world's vertical speed limit, m/s; absent: "
                                "the method page's 0.5.")
    w_rate: float | None = Field(None, gt=0, le=100.0, strict=True,
                                 description="A 3D world's rate limit of the commanded "
                                 "vertical speed, m/s^2; absent: the method page's 0.5.")


class ModelError(_Model):
    """Factors on the plant's Table 2 terms; the planner and the tracker keep the nominal
    model (scenario-format.md, optional additions)."""

    mass: float = Field(1.0, gt=0, le=100, strict=True,
                        description="Factor on the inertia terms.")
    damping: float = Field(1.0, gt=0, le=100, strict=True,
                           description="Factor on the damping terms.")
