"""JSON request bodies: decoded, checked and validated off the event loop, at a bounded
cost, with a bounded error report.

A body (at most AUV_MAX_REQUEST_BYTES) is decoded in a worker thread, never on the event
loop; a large one by the pure-Python scanner, which lets the event loop take the GIL
every few milliseconds where the C decoder would hold it for the whole body. Its values
are counted (more than AUV_MAX_JSON_VALUES: 413), checked for what no scenario file can
hold (planner.contract.jsonvalue), and validated against the route's body model in the
same thread: the cost of a body of 180,000 unknown keys is bounded by the value cap, and
its errors are reported as the first MAX_REPORTED ones and a count.
"""

from __future__ import annotations

import json
import json.scanner
from typing import Any

from fastapi.exceptions import RequestValidationError
from pydantic import TypeAdapter, ValidationError

from planner.contract.jsonvalue import MAX_JSON_DEPTH, json_value_errors
from server.api.problems import MAX_REPORTED, ProblemError, invalid_problem

C_DECODE_BYTES = 64 * 1024  # below this the C decoder holds the GIL for ~5 ms at most


def _python_decoder() -> json.JSONDecoder:
    dec = json.JSONDecoder()
    dec.scan_once = json.scanner.py_make_scanner(dec)  # type: ignore[attr-defined]
    return dec


_PY_DECODER = _python_decoder()


def decode(raw: bytes) -> Any:
    """The body's JSON value. Raises what json.loads raises (JSONDecodeError,
    UnicodeDecodeError) and ProblemError (422) for nesting too deep to decode."""
    try:
        if len(raw) <= C_DECODE_BYTES:
            return json.loads(raw)
        text = raw.decode(json.detect_encoding(raw), "surrogatepass")
        return _PY_DECODER.decode(text)
    except RecursionError:
        msg = f"nested more than {MAX_JSON_DEPTH} levels deep"
        raise ProblemError(422, f"(body): {msg}", [f"(body): {msg}"]) from None


def count_values(value: Any, cap: int) -> int:
    """Values in a decoded JSON value (containers, their items, scalars), counted up to
    `cap + 1`: iterative, so any depth is safe, and it stops once over the cap."""
    n, stack = 0, [value]
    while stack and n <= cap:
        v = stack.pop()
        n += 1
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return n


def check(value: Any, max_values: int) -> None:
    """ProblemError when the value is over the value cap (413) or holds what no scenario
    file can (422, naming the field)."""
    n = count_values(value, max_values)
    if n > max_values:
        msg = (f"more than {max_values:,} values (numbers, strings, list items, object "
               "members), the limit AUV_MAX_JSON_VALUES; send a smaller body")
        raise ProblemError(413, f"(body): {msg}", [f"(body): {msg}"])
    bad = json_value_errors(value)
    if bad:
        raise ProblemError(422, bad[0] + (f" (and {len(bad) - 1} more)" if len(bad) > 1
                                          else ""), bad)


class Prevalidated:
    """A body value already validated by its route's model (see CheckedRoute)."""

    __slots__ = ("value",)

    def __init__(self, value: Any):
        self.value = value


class _TakesPrevalidated:
    """Annotated metadata of a route's body: a Prevalidated value is taken as it is (it
    was validated in the route's thread; validating a Scenario instance again would
    rebuild its geometry on the event loop); anything else is validated as usual. The
    JSON Schema is the model's."""

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import core_schema

        def take(value: Any, validate_: Any) -> Any:
            return value.value if isinstance(value, Prevalidated) else validate_(value)

        return core_schema.no_info_wrap_validator_function(take, handler(source))


CHECKED = _TakesPrevalidated()
"""`body: Annotated[Model, Body(), CHECKED]`: the route's body arrives validated."""


def validate(adapter: TypeAdapter, value: Any) -> Any:
    """The body validated by the route's model; ProblemError (422) naming the first
    MAX_REPORTED fields at fault and how many there are."""
    try:
        return adapter.validate_python(value, from_attributes=True)
    except ValidationError as exc:
        errors = exc.errors(include_url=False, include_context=True, include_input=False)
        raise invalid_problem([{**e, "loc": ("body", *e["loc"])} for e in errors[:MAX_REPORTED]],
                              exc.error_count()) from None


def prepare(raw: bytes, adapter: TypeAdapter | None, max_values: int,
            json_body: bool = True) -> Any:
    """Decode, check and (with an adapter) validate a body: run in a worker thread. A
    body that is not JSON is the RequestValidationError FastAPI itself would raise; one
    sent as another media type is validated as its bytes (and refused by the model)."""
    if not json_body:
        return raw if adapter is None else validate(adapter, raw)
    try:
        value = decode(raw)
    except json.JSONDecodeError as e:
        raise RequestValidationError([{"type": "json_invalid", "loc": ("body", e.pos),
                                       "msg": "JSON decode error", "input": {},
                                       "ctx": {"error": e.msg}}]) from None
    except (UnicodeDecodeError, ValueError):
        raise ProblemError(400, "the body is not decodable: send UTF-8 JSON",
                           ["(body): not decodable"]) from None
    check(value, max_values)
    return value if adapter is None else validate(adapter, value)
