"""POST /api/scenarios/coast: real coastlines over REST (planner.worlds.coast)."""

from __future__ import annotations

import sys
import threading
import time

import pytest

from planner.contract.scenario import parse_scenario
from planner.worlds import coast

KORNATI = [15.0, 43.5, 15.7, 44.1]
SMALL = {"bbox": KORNATI, "resolution": 1.0}  # within the test app's limits


def _problem(r, status: int, field: str) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["status"] == status and body["errors"][0]["field"] == field, body
    return body


@pytest.mark.parametrize("body, field", [
    ({"bbox": [15.0, 43.5, 15.7]}, "bbox[3]"),
    ({"bbox": [15.0, 43.5, 15.7, 95.0]}, "bbox[3]"),
    ({"bbox": [15.7, 43.5, 15.0, 44.1]}, "bbox"),
    ({"bbox": KORNATI, "size": -1}, "size"),
    ({"bbox": KORNATI, "sensing": "sonar"}, "sensing"),
    ({"bbox": KORNATI, "start": [1.0]}, "start[1]"),
    ({"bbox": KORNATI, "colour": "blue"}, "colour"),
    ({"bbox": KORNATI, "size": 1000.0}, "resolution"),  # over the test's grid-node limit
])
def test_bad_input_is_422_naming_the_field(client, body, field, monkeypatch):
    monkeypatch.setattr(coast, "landmask", lambda progress=None: pytest.fail("mask loaded"))
    body = _problem(client.post("/api/scenarios/coast", json=body), 422, field)
    assert body["detail"]


def test_missing_extra_is_503_saying_how_to_install(client, monkeypatch):
    monkeypatch.setitem(sys.modules, "roaring_landmask", None)
    body = _problem(client.post("/api/scenarios/coast", json=SMALL), 503,
                    "(server)")
    assert "pip install 'auv-sandbox[coast]'" in body["detail"]


def test_a_slow_import_does_not_block_the_server(client, monkeypatch):
    """The import runs in a thread: other requests are answered meanwhile, and the
    request itself ends at the time bound with a 504."""
    from server.api.routes import coast as api

    def slow(*args, **kwargs):
        time.sleep(3.0)
        raise AssertionError("abandoned at the time bound")

    monkeypatch.setattr(coast, "import_coast", slow)
    monkeypatch.setattr(api, "TIMEOUT_S", 1.5)
    answers: dict = {}

    def post() -> None:
        t0 = time.monotonic()
        answers["coast"] = client.post("/api/scenarios/coast", json=SMALL)
        answers["coast_s"] = time.monotonic() - t0

    worker = threading.Thread(target=post)
    worker.start()
    time.sleep(0.3)  # the import is under way
    t0 = time.monotonic()
    assert client.get("/api/health").status_code == 200
    health_s = time.monotonic() - t0
    worker.join(timeout=10)
    assert health_s < 1.0 and "coast" in answers
    _problem(answers["coast"], 504, "(request)")
    assert answers["coast_s"] < 2.9  # answered at the bound, not when the thread ended
    time.sleep(1.6)  # let the abandoned thread finish before the next test


@pytest.fixture(scope="module")
def gshhg():
    pytest.importorskip("roaring_landmask")
    return coast.landmask()  # shared by every test in the process


def test_kornati_box_returns_a_valid_scenario(client, gshhg):
    r = client.post("/api/scenarios/coast", json={"bbox": KORNATI, "sensing": "global",
                                                  "name": "kornati", "resolution": 1.0})
    assert r.status_code == 200, r.text
    sc = parse_scenario(r.json())
    assert sc.name == "kornati" and sc.sensing.mode == "global"
    assert "GSHHG" in sc.description and sc.metadata["bbox"] == KORNATI
    assert len(sc.obstacles[0].rows) == 50  # cells of 2 m: twice the resolution


def test_box_without_water_is_422_on_bbox(client, gshhg):
    body = _problem(client.post("/api/scenarios/coast",
                                json={"bbox": [20.0, 20.0, 20.5, 20.5],
                                      "resolution": 1.0}), 422, "bbox")
    assert "no water" in body["detail"]


def test_start_on_land_is_422_on_start(client, gshhg):
    body = _problem(client.post("/api/scenarios/coast",
                                json={"bbox": KORNATI, "start": [99.5, 99.5],
                                      "resolution": 1.0}), 422, "start")
    assert "on land" in body["detail"]
