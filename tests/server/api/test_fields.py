"""GET/POST /api/fields: arrival time and barrier as arrays with their grid, or a PNG."""

from __future__ import annotations

from tests.helpers.rest import tiny


def test_fields_of_a_bundled_scenario_as_arrays(client):
    r = client.get("/api/fields", params={"scenario": "convergence"})
    assert r.status_code == 200, r.text
    body = r.json()
    ny, nx = body["grid"]["shape"]
    for name in ("arrival_time", "barrier", "known"):
        assert body[name]["shape"] == [ny, nx]
        assert len(body[name]["values"]) == ny and len(body[name]["values"][0]) == nx
    assert body["grid"]["resolution"] == 0.5 and body["d_clip"] > 0


def test_fields_of_a_posted_scenario(client):
    r = client.post("/api/fields", json={"scenario": tiny(), "t": 0})
    assert r.status_code == 200
    body = r.json()
    assert body["grid"]["shape"] == [21, 21]
    # the barrier is zero on the obstacle and positive in open water
    h = body["barrier"]["values"]
    assert h[10][10] <= 1e-9 and h[2][2] > 0
    # arrival time shrinks toward the goal
    T = body["arrival_time"]["values"]
    assert T[17][17] < T[2][2]


def test_fields_png(client):
    r = client.get("/api/fields", params={"scenario": "convergence", "format": "png",
                                          "field": "arrival_time"})
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    assert r.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_fields_png_by_accept_header(client):
    r = client.post("/api/fields", json={"scenario": tiny()}, headers={"accept": "image/png"})
    assert r.status_code == 200 and r.content[:4] == b"\x89PNG"


def test_fields_unknown_scenario_404(client):
    r = client.get("/api/fields", params={"scenario": "nowhere"})
    assert r.status_code == 404
    assert r.json()["errors"][0]["field"] == "scenario"


def test_fields_bad_format_422(client):
    r = client.get("/api/fields", params={"scenario": "convergence", "format": "gif"})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "format"


def test_fields_too_many_cells_413(client):
    r = client.post("/api/fields", json={"scenario": tiny(
        map={"width": 300, "height": 300, "resolution": 1.0})})
    assert r.status_code == 413
    assert r.json()["errors"][0]["field"] == "scenario.map.resolution"  # the full path in the body


def test_local_sensing_fields_show_the_first_sonar_scan(client):
    body = client.get("/api/fields", params={"scenario": "narrow-waterway"}).json()
    known = body["known"]["values"]
    assert any(any(row) for row in known)  # the walls within 30 m of the start
    assert min(min(v for v in row if v is not None) for row in body["barrier"]["values"]) < 0
    # (90, 90) is far beyond the first scan: nothing known there
    assert not known[180][180]
