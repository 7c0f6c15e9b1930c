"""What every model of the scenario contract shares: the error, the base model and the
bounded number types (planner/contract/scenario.py and planner/contract/extras.py build on it)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field


class ScenarioError(ValueError):
    """A scenario that breaks the contract; `errors` are 'field.path: problem' strings."""

    def __init__(self, errors: list[str]):
        self.errors = errors
        super().__init__("; ".join(errors))


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# Numbers are strict (pydantic strict mode on the field): "20" and true are refused where
# a number is expected, never coerced to 20.0 or 1.0 m. JSON arrays still give tuples.
MAX_COORD = 1e6  # metres: keeps every geometry operation finite
Coord = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD, strict=True)]
Length = Annotated[float, Field(gt=0, le=MAX_COORD, strict=True)]
Point = Annotated[tuple[Coord, Coord], Field(strict=False)]
MAX_SUBSTEPS = 10_000_000



_Model = Model  # its name inside the scenario modules
