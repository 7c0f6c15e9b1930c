"""The class board over REST: JSON and CSV export, newer rows only with `since`, and
problem details for an unknown class or a server without the live view."""

from __future__ import annotations

import json

from fastapi.testclient import TestClient

from server.app import create_app
from server.session.classroom import Classroom
from tests.helpers.rest import test_settings

ROW = {"seq": 1, "student": "Ann", "planner": "mpc-fmcbf", "params": {"gamma": 0.2},
       "status": "reached", "min_clearance": 1.26, "travel_time": 67.1,
       "path_length": 131.2, "world": "moving-obstacles", "edited": False,
       "finished_at": "2025-01-01T10:00:00Z"}


def test_the_board_exports_as_json_and_csv(tmp_path):
    app = create_app(test_settings(tmp_path))
    with TestClient(app) as client:
        assert client.get("/api/classes/ABCDE/runs").status_code == 503  # no live view
        room = app.state.classroom = Classroom()
        c = room.create()
        c.runs.append(dict(ROW))
        c.runs.append({**ROW, "seq": 2, "student": "Bob", "status": "collided",
                       "params": {}})
        c.seq = 2
        r = client.get(f"/api/classes/{c.code.lower()}/runs")
        assert r.status_code == 200
        body = r.json()
        assert body["code"] == c.code and body["last_seq"] == 2
        assert [x["student"] for x in body["runs"]] == ["Ann", "Bob"]
        assert body["runs"][0]["params"] == {"gamma": 0.2}
        assert [x["seq"] for x in client.get(f"/api/classes/{c.code}/runs?since=1"
                                             ).json()["runs"]] == [2]
        csv = client.get(f"/api/classes/{c.code}/runs?format=csv")
        assert csv.headers["content-type"].startswith("text/csv")
        lines = csv.text.splitlines()
        assert lines[0] == ("seq,student,planner,params,status,min_clearance,travel_time,"
                            "path_length,world,edited,finished_at")
        assert lines[1].startswith('1,Ann,mpc-fmcbf,"{""gamma"": 0.2}",reached,1.26,67.1')
        assert json.loads(lines[1].split('"', 1)[1].rsplit('"', 1)[0].replace('""', '"')) \
            == {"gamma": 0.2}
        miss = client.get("/api/classes/ZZZZZ/runs")
        assert miss.status_code == 404 and "no class 'ZZZZZ'" in miss.json()["detail"]
        bad = client.get("/api/classes/not-a-code!/runs")
        assert bad.status_code == 422
