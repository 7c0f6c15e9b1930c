"""Property-based: every endpoint of the app's own OpenAPI schema, fuzzed by schemathesis,
answers no 5xx and nothing the schema does not describe."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.app import create_app
from tests.helpers.rest import test_settings, tiny, wait_job

CHECKS = [not_a_server_error, response_schema_conformance, status_code_conformance,
          content_type_conformance]

# The schema is loaded when the module is collected (schemathesis' lazy fixture loader
# does not work with this pytest), so the app's data folder is made here and removed by
# the fixture below. Loading starts the app's lifespan; schemathesis ends it after each
# test and starts it again on the next request, so the store is seeded first, by a
# separate app on the same folder: a finished job, so GET /api/jobs lists real items.
DATA_DIR = Path(tempfile.mkdtemp(prefix="auv-schemathesis-"))
SETTINGS = test_settings(DATA_DIR, plan_max_sim_time=20.0, max_sim_time=20.0,
                         max_runs_per_job=4, fields_max_grid_cells=5000)
with TestClient(create_app(SETTINGS)) as _seed:
    wait_job(_seed, _seed.post("/api/jobs", json={"scenario": tiny(
        simulation={"max_time": 10})}).json()["id"])
APP = create_app(SETTINGS)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@pytest.fixture(scope="module", autouse=True)
def remove_data_dir():
    yield
    shutil.rmtree(DATA_DIR, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=6, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
def test_every_endpoint_conforms(case):
    case.call_and_validate(checks=CHECKS)
