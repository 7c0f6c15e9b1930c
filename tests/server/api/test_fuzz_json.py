"""Property-based: JSON that no scenario file can hold (nesting deeper than the limit,
lone surrogates, non-finite numbers), placed anywhere in a body of any of the four
endpoints that take scenarios, is a 422 problem naming the field; never a 5xx."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from server.app import create_app
from tests.helpers.rest import test_settings, tiny

SURROGATES = st.integers(0xD800, 0xDFFF).map(lambda c: f"\\u{c:04x}")


@st.composite
def deep_values(draw) -> str:
    """JSON text nested 65 to 900 levels (arrays or objects)."""
    depth = draw(st.integers(65, 900))
    kinds = draw(st.lists(st.sampled_from(["[", "{"]), min_size=depth, max_size=depth))
    text = draw(st.sampled_from(["0", '"x"', "null", "[]"]))
    for k in reversed(kinds):
        text = f"[{text}]" if k == "[" else '{"k": ' + text + "}"
    return text


@st.composite
def surrogate_strings(draw) -> str:
    """A JSON string literal with at least one lone surrogate among ordinary text (each
    surrogate followed by a space, so a high and a low one never pair into a valid
    character such as \\ud800\\udc00)."""
    parts = draw(st.lists(st.one_of(st.text("abc xyz", max_size=3),
                                    SURROGATES.map(lambda e: e + " ")),
                          min_size=1, max_size=4))
    return '"' + "".join(parts) + draw(SURROGATES) + '"'


# where the bad value goes in the scenario: (text to replace, raw JSON with {v}, field)
PLACES = [
    ('"name": "tiny"', '"name": {v}', "name"),
    ('"name": "tiny"', '"name": "tiny", "description": {v}', "description"),
    ('"name": "tiny"', '"name": "tiny", "metadata": {{"x": {v}}}', "metadata.x"),
    ('"name": "tiny"', '"name": "tiny", "metadata": {{"list": [1, {v}]}}', "metadata.list[1]"),
]
ENDPOINTS = {"plan": ("/api/plan", "{s}", ""),
             "validate": ("/api/scenarios/validate", "{s}", ""),
             "jobs": ("/api/jobs", '{{"runs": [{s}]}}', "runs[0]."),
             "fields": ("/api/fields", '{{"scenario": {s}}}', "scenario.")}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with TestClient(create_app(test_settings(tmp_path_factory.mktemp("fuzz")))) as c:
        yield c


def _post(client, endpoint: str, place: tuple[str, str, str], value: str):
    old, new, field = place
    path, wrap, prefix = ENDPOINTS[endpoint]
    scenario = json.dumps(tiny()).replace(old, new.format(v=value), 1)
    body = wrap.format(s=scenario)
    r = client.post(path, content=body, headers={"content-type": "application/json"})
    return r, prefix + field


FUZZ = settings(max_examples=25, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


@FUZZ
@given(value=st.one_of(deep_values(), surrogate_strings(),
                       st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999"])),
       endpoint=st.sampled_from(sorted(ENDPOINTS)), place=st.sampled_from(PLACES))
def test_unrepresentable_json_is_422_naming_the_field(client, value, endpoint, place):
    r, field = _post(client, endpoint, place, value)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"] == "application/problem+json"
    first = r.json()["errors"][0]
    assert first["field"].startswith(field), (first, field)
