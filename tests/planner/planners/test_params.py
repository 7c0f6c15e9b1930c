"""Typed planner parameters: strict types, bounds that are the JSON Schema's, errors
that name `planner.params.<name>`, and the scenario schema typed per planner."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from planner.cli import main
from planner.planners.base import (
    ParamError,
    available,
    param_names,
    params_schema,
    parse_params,
    planner_class,
)
from planner.planners.mpc import MPCParams


@pytest.mark.parametrize(("name", "value", "problem"), [
    ("gamma", "0.2", "valid number"),      # text for a number
    ("gamma", True, "valid number"),       # a bool for a number
    ("horizon", 20.0, "valid integer"),    # a float for an int
    ("horizon", True, "valid integer"),
    ("no_reversing", 1, "valid boolean"),  # an int for a bool
    ("no_reversing", "true", "valid boolean"),
    ("d_clip", "null", "valid number"),    # the text "null" is not null
    ("gamma", math.inf, "finite number"),
    ("solver", "ipopt", "'sampled' or 'casadi'"),
    ("fmm_order", 3, "1 or 2"),
])
def test_a_value_of_the_wrong_type_is_refused_naming_the_parameter(name, value, problem):
    with pytest.raises(ParamError) as err:
        parse_params(MPCParams, {name: value}, "mpc-fmcbf")
    assert str(err.value).startswith(f"planner.params.{name}: ")
    assert problem in str(err.value)


def test_an_int_is_taken_for_a_float_and_null_for_an_optional():
    p = parse_params(MPCParams, {"gamma": 1, "d_clip": None}, "mpc-fmcbf")
    assert p.gamma == 1.0 and isinstance(p.gamma, float) and p.d_clip is None


def test_the_constructor_and_replace_check_as_parse_does():
    with pytest.raises(ParamError, match=r"^planner\.params\.gamma: .*less than or equal to 1"):
        MPCParams(gamma=1.5)
    with pytest.raises(ParamError, match=r"^planner\.params\.horizon: "):
        dataclasses.replace(MPCParams(), horizon=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        MPCParams().gamma = 0.1  # type: ignore[misc]


def test_every_problem_is_kept_the_first_in_the_message():
    with pytest.raises(ParamError) as err:
        MPCParams(gamma=-1.0, horizon=0)
    assert [e.split(":")[0] for e in err.value.errors] == ["planner.params.gamma",
                                                           "planner.params.horizon"]
    assert str(err.value) == err.value.errors[0]


def _numeric(prop: dict) -> dict:
    return next((b for b in prop.get("anyOf", ()) if b.get("type") != "null"), prop)


@pytest.mark.parametrize("planner", ["mpc-fmcbf", "mpc-apfcbf", "mpc-dc", "astar", "fmm",
                                     "qlearning"])
def test_the_schema_bounds_are_the_ones_validation_enforces(planner):
    """At each bound of the schema the edge value is accepted and one just beyond is
    refused naming the parameter (the live panel's widgets take their range from it)."""
    cls = planner_class(planner).Params
    props = params_schema(cls)["properties"]
    assert set(props) == param_names(planner)
    checked = 0
    for name, prop in props.items():
        assert prop.get("description"), f"{planner}.{name} has no description"
        p = _numeric(prop)
        if p.get("type") not in ("number", "integer"):
            continue
        unit = 1 if p["type"] == "integer" else 1e-9
        edges = [(p.get("minimum"), -unit, True), (p.get("maximum"), unit, True),
                 (p.get("exclusiveMinimum"), 0, False), (p.get("exclusiveMaximum"), 0, False)]
        for edge, beyond, inclusive in edges:
            if edge is None:
                continue
            edge = int(edge) if p["type"] == "integer" else float(edge)
            if inclusive:
                try:
                    parse_params(cls, {name: edge}, planner)
                except ParamError as exc:  # a check across fields may refuse the edge
                    assert not exc.errors[0].startswith(f"planner.params.{name}: Input")
            with pytest.raises(ParamError, match=rf"^planner\.params\.{name}: "):
                parse_params(cls, {name: edge + beyond}, planner)
            checked += 1
    assert checked >= 3


def test_the_cli_schema_types_planner_params_for_every_registered_planner(capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    spec = schema["$defs"]["PlannerSpec"]
    branches = {b["properties"]["name"]["const"]: b for b in spec["oneOf"]}
    assert sorted(branches) == available()
    for name, branch in branches.items():
        params = branch["properties"]["params"]
        assert set(params["properties"]) == param_names(name)
        assert params["additionalProperties"] is False  # an unknown parameter is refused
        assert ("required" in branch) == (name != "mpc-fmcbf")  # the default may omit name
    gamma = branches["mpc-fmcbf"]["properties"]["params"]["properties"]["gamma"]
    assert (gamma["type"], gamma["exclusiveMinimum"], gamma["maximum"], gamma["default"],
            gamma["unit"]) == ("number", 0.0, 1.0, 0.035, "1/step")
    tile = branches["mpc-dc"]["properties"]["params"]["properties"]["tile"]
    assert tile["unit"] == "m" and tile["minimum"] == 0.0
