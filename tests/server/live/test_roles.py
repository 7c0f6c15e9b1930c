"""A tab's role from its websocket path, and a tab that reconnects (a Wi-Fi blip, a
reload, a server too busy to answer its pings) gets its own session back."""

from __future__ import annotations

import types

import pytest

from planner.contract.scenario import load_scenario
from server.live import roles
from server.session.classroom import Classroom
from server.session.manager import SessionManager
from server.session.shares import Shares


class FakeView:
    owns_session = True

    def __init__(self, live, client, session):
        self.session, self.closed = session, False
        self.panel = types.SimpleNamespace(share=None)

    def close(self):
        self.closed = True


@pytest.fixture
def live():
    conns = {}
    lv = types.SimpleNamespace(
        server=types.SimpleNamespace(_websock_server=types.SimpleNamespace(
            _live_connections=conns)),
        manager=SessionManager(load_scenario("convergence"), max_sessions=8),
        classroom=Classroom(), shares=Shares(), views={}, warmup=None, conns=conns)
    yield lv
    lv.manager.stop()


def _tab(live, cid: int, path: str):
    live.conns[cid] = types.SimpleNamespace(request=types.SimpleNamespace(path=path,
                                                                          headers={}))
    client = types.SimpleNamespace(client_id=cid, gui=types.SimpleNamespace(
        add_markdown=lambda text: setattr(client, "said", text)))
    roles.connect(live, client, FakeView)
    return client


def test_paths_name_roles():
    assert roles.parse("/") == roles.Role("own")
    assert roles.parse("/?tab=ab12") == roles.Role("own", tab="ab12")
    assert roles.parse("/fork/Tok-en_1?tab=x") == roles.Role("fork", "Tok-en_1", tab="x")
    assert roles.parse("/follow/0a1b2c3d") == roles.Role("follow", "0a1b2c3d")
    assert roles.parse("/follow/class/ABCDE") == roles.Role("follow-class", "ABCDE")
    assert roles.parse("/class/ABCDE?name=Ann%20B&tab=t") == roles.Role(
        "class", "ABCDE", name="Ann B", tab="t")
    assert roles.parse("/teach/ABCDE?key=k") == roles.Role("teach", "ABCDE", key="k")
    assert roles.parse("/tab=<script>?tab=<b>x").tab == "bx"  # an id is letters and digits
    assert roles.parse("/anything/else").kind == "own"


def test_a_reconnecting_tab_gets_its_session_back(live, monkeypatch):
    _tab(live, 1, "/?tab=abc")
    s = live.views[1].session
    s.world.add_obstacle({"kind": "circle", "center": [60.0, 40.0], "radius": 3.0})
    roles.disconnect(live, types.SimpleNamespace(client_id=1))
    assert not s.closed and live.manager.list() == [s]  # waiting for the tab
    _tab(live, 2, "/?tab=abc")
    assert live.views[2].session is s and len(s.world.scenario.obstacles) == 1
    _tab(live, 3, "/?tab=other")  # another tab: a session of its own
    assert live.views[3].session is not s
    roles.disconnect(live, types.SimpleNamespace(client_id=2))
    monkeypatch.setattr(roles, "GRACE_S", 0.0)
    roles._purge(live)  # the tab did not come back in time: closed
    assert s.closed and s not in live.manager.list()


def test_a_tab_without_an_id_closes_its_session_at_once(live):
    _tab(live, 1, "/")
    s = live.views[1].session
    roles.disconnect(live, types.SimpleNamespace(client_id=1))
    assert s.closed and live.manager.list() == []


def test_a_role_that_cannot_be_honoured_is_said_on_the_page(live):
    c = _tab(live, 1, "/class/NOPE2?name=Ann")
    assert "could not be opened" in c.said and "no class 'NOPE2'" in c.said
    assert live.views == {} and live.manager.list() == []
