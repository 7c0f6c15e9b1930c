"""Property-based: every endpoint of the app's own OpenAPI schema, fuzzed by schemathesis
with every check it has, answers no 5xx and nothing the schema does not describe.

Collecting this module costs nothing: the app, its data folder (pytest's tmp_path) and
the schema are made by fixtures when the tests run (schemathesis' lazy loader).
"""

from __future__ import annotations

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import CHECKS, load_all_checks
from schemathesis.config import SchemathesisConfig

from server.app import create_app
from server.session.classroom import Classroom
from tests.helpers.rest import test_settings, tiny, wait_job
from tests.server.api.test_classes import ROW as CLASS_ROW

load_all_checks()
ALL_CHECKS = list(CHECKS.get_all())


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory):
    """A finished job in the store (so GET /api/jobs lists real items), then the app
    whose schema is fuzzed."""
    data = tmp_path_factory.mktemp("auv-schemathesis")
    cfg = test_settings(data, plan_max_sim_time=20.0, max_sim_time=20.0, max_runs_per_job=4,
                        fields_max_grid_cells=5000)
    with TestClient(create_app(cfg)) as seed:
        wait_job(seed, seed.post("/api/jobs", json={"scenario": tiny(
            simulation={"max_time": 10})}).json()["id"])
    # A body over the server's limits (413) rejects invalid data too; and data the schema
    # allows may still break rules it cannot state: a hull overlapping an obstacle, a grid
    # over AUV_MAX_GRID_CELLS (422, 413), the fields' concurrency cap (503)
    config = SchemathesisConfig.from_dict({"checks": {
        "negative_data_rejection": {"expected-statuses": [
            "400", "401", "403", "404", "405", "406", "409", "413", "415", "422", "428",
            "429"]},
        "positive_data_acceptance": {"expected-statuses": [
            "2xx", "3xx", "401", "403", "404", "409", "413", "422", "429", "503"]}}})
    app = create_app(cfg)
    # the class board as `auv-sandbox serve` has it (its 503 without the live view is
    # tests/server/api/test_classes.py's): a class with one run, so 200s are checked too
    app.state.classroom = room = Classroom()
    board = room.create()
    board.runs.append(dict(CLASS_ROW))
    board.seq = 1
    return schemathesis.openapi.from_asgi("/openapi.json", app, config=config)


schema = schemathesis.pytest.from_fixture("api_schema")


@pytest.fixture(autouse=True)
def _node_id(request):
    """schemathesis' lazy loader reads and renames `node._nodeid`, which pytest 9 no longer
    has (its `nodeid` is a property over `_nodeid` no more): give it one."""
    if not hasattr(request.node, "_nodeid"):
        request.node._nodeid = request.node.nodeid


@schema.parametrize()
@settings(max_examples=6, deadline=None, database=None,
          suppress_health_check=list(HealthCheck))
def test_every_endpoint_conforms(case):
    case.call_and_validate(checks=ALL_CHECKS)
