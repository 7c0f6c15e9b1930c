"""POST /api/scenarios/coast: real coastlines over REST (planner.worlds.coast)."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from planner.contract.scenario import parse_scenario
from planner.worlds import coast
from server.jobs.lane import WorkLane
from tests.helpers.rest import tiny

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
    assert client.app.state.coast_lane.pids() == []  # refused before any worker started


def test_missing_extra_is_503_saying_how_to_install(client, monkeypatch):
    monkeypatch.setitem(sys.modules, "roaring_landmask", None)
    body = _problem(client.post("/api/scenarios/coast", json=SMALL), 503,
                    "(server)")
    assert "pip install 'auv-sandbox[coast]'" in body["detail"]
    assert client.app.state.coast_lane.pids() == []  # known at once: no worker started


def held_import(payload: dict) -> dict:
    """An import that holds its worker until the test lets it go (a file appears)."""
    gate = Path(payload["name"])
    (gate.parent / "started").write_text(str(os.getpid()))
    deadline = time.monotonic() + 30
    while not gate.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    return {"scenario": {**tiny(), "name": "held"}} if gate.exists() else {"error": [
        "(test)", "never let go"]}


@pytest.fixture
def held(client, tmp_path):
    """The app's coast lane replaced by one running `held_import` (idle after 0.2 s)."""
    state = client.app.state
    before = state.coast_lane
    state.coast_lane = WorkLane(held_import, 1, 2, idle_s=0.2)
    yield tmp_path
    state.coast_lane.close()
    state.coast_lane = before


def _wait_for(path: Path) -> None:
    deadline = time.monotonic() + 60
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


def test_an_import_runs_in_a_worker_and_the_server_answers_meanwhile(client, held):
    gate = held / "go"
    answers: dict = {}
    post = threading.Thread(target=lambda: answers.update(coast=client.post(
        "/api/scenarios/coast", json={**SMALL, "name": str(gate)})))
    post.start()
    _wait_for(held / "started")  # the import is under way in its worker
    worker = int((held / "started").read_text())
    assert worker != os.getpid() and worker in client.app.state.coast_lane.pids()
    assert client.get("/api/health").status_code == 200  # answered while it is held
    assert post.is_alive() and "coast" not in answers
    gate.write_text("")
    post.join(timeout=60)
    assert answers["coast"].status_code == 200 and answers["coast"].json()["name"] == "held"
    gone, alive = psutil.wait_procs([psutil.Process(worker)], timeout=30)
    assert not alive  # retired once idle: what it loaded is not kept


def test_a_third_import_while_two_are_under_way_is_503_retry_after(client, held):
    """Two imports computed or waiting at once (one held in the worker, one queued
    behind it); one more is refused at once, with Retry-After, and the two finish."""
    gate, answers = held / "go", {}
    posts = [threading.Thread(target=lambda i=i: answers.update({i: client.post(
        "/api/scenarios/coast", json={**SMALL, "name": str(gate)})})) for i in range(2)]
    for p in posts:
        p.start()
    lane = client.app.state.coast_lane
    _wait_for(held / "started")
    deadline = time.monotonic() + 60
    while lane.busy < 2:
        assert time.monotonic() < deadline, "the second import never reached the lane"
        time.sleep(0.02)
    r = client.post("/api/scenarios/coast", json={**SMALL, "name": str(gate)})
    body = _problem(r, 503, "(server)")
    assert r.headers["retry-after"] == "5" and "2 coast imports" in body["detail"]
    gate.write_text("")
    for p in posts:
        p.join(timeout=60)
    assert [answers[i].status_code for i in range(2)] == [200, 200]


def test_a_timed_out_import_is_504_and_its_worker_is_stopped(client, held, monkeypatch):
    from server.api.routes import coast as api

    monkeypatch.setattr(api, "TIMEOUT_S", 2.0)
    lane, worker = client.app.state.coast_lane, []

    def watch() -> None:  # the worker, seen while the request is in flight
        deadline = time.monotonic() + 30
        while not lane.pids() and time.monotonic() < deadline:
            time.sleep(0.005)
        worker.extend(psutil.Process(pid) for pid in lane.pids())

    seen = threading.Thread(target=watch)
    seen.start()
    r = client.post("/api/scenarios/coast", json={**SMALL, "name": str(held / "never")})
    seen.join(timeout=60)
    _problem(r, 504, "(request)")
    gone, alive = psutil.wait_procs(worker, timeout=30)
    assert worker and not alive  # killed, not left to finish (and keep its mask)
    assert not (held / "never").exists()


@pytest.fixture(scope="module")
def gshhg():
    pytest.importorskip("roaring_landmask")


def test_the_land_mask_is_never_loaded_in_the_server(client, gshhg):
    coast._load.cache_clear()  # a mask the library's own tests loaded in this process
    r = client.post("/api/scenarios/coast", json={"bbox": KORNATI, "resolution": 1.0})
    assert r.status_code == 200, r.text
    assert coast._load.cache_info().currsize == 0  # loaded in the coast worker only
    assert "roaring_landmask" in sys.modules  # the package was there to be asked for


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
