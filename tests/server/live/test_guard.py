"""The live view's own port obeys the API's host rules: a real websocket client with a
foreign Origin or a foreign Host header is refused before a session exists; one from an
accepted page gets the live view."""

from __future__ import annotations

import http.client

import pytest
import viser
import websockets.sync.client as ws_client
from websockets.exceptions import InvalidStatus

from planner.contract.scenario import load_scenario
from server.api.middleware import accepted_hosts
from server.live.guard import check, origin_host
from server.live.view import LiveServer
from server.session.manager import SessionManager

PROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture
def live():
    mgr = SessionManager(load_scenario("convergence"), max_sessions=4)
    srv = LiveServer(mgr, "127.0.0.1", 0, hosts=accepted_hosts("127.0.0.1", "lab.example"))
    srv.start()
    yield srv, mgr
    srv.stop()
    mgr.stop()


def _connect(port: int, origin: str | None):
    headers = {"Origin": origin} if origin else {}
    return ws_client.connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL],
                             additional_headers=headers, open_timeout=20)


def test_a_page_from_another_site_cannot_open_the_live_view(live):
    srv, mgr = live
    with pytest.raises(InvalidStatus) as exc:
        _connect(srv.port, "http://evil.example")
    assert exc.value.response.status_code == 403
    assert b"evil.example" in exc.value.response.body
    with pytest.raises(InvalidStatus) as exc:
        _connect(srv.port, "null")  # a sandboxed frame or a file: page
    assert exc.value.response.status_code == 403
    assert mgr.list() == [] and srv.views == {}


def test_a_foreign_host_header_gets_421_on_the_live_port(live):
    srv, _ = live
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=20)
    conn.request("GET", "/", headers={"Host": f"rebound.example:{srv.port}"})
    r = conn.getresponse()
    assert r.status == 421 and b"AUV_ALLOWED_HOSTS" in r.read()
    conn.request("GET", "/", headers={"Host": f"lab.example:{srv.port}"})  # an allowed name
    r = conn.getresponse()
    assert r.status == 200 and b"<html" in r.read().lower()
    conn.close()


@pytest.mark.parametrize("origin", ["http://127.0.0.1:8000", "http://lab.example:8000",
                                    None])
def test_an_accepted_page_gets_its_live_view(live, origin):
    """The landing page's origin (another port of an accepted host), or a client that
    sends no Origin (not a browser page), is served: viser's messages arrive."""
    srv, _ = live
    with _connect(srv.port, origin) as ws:
        msg = ws.recv(timeout=20)
        assert isinstance(msg, bytes) and len(msg) > 0


def test_the_rule_itself():
    hosts = accepted_hosts("127.0.0.1")
    assert check(hosts, "127.0.0.1:8080", "http://localhost:8000", True) is None
    assert check(hosts, "evil.example:8080", None, False)[0] == 421
    assert check(hosts, "127.0.0.1:8080", "https://evil.example", True)[0] == 403
    assert check(hosts, "127.0.0.1:8080", "https://evil.example", False) is None  # a GET
    assert check(None, "evil.example", "http://evil.example", True) is None  # '*'
    assert origin_host("http://Lab.Example:8000") == "lab.example"
    assert origin_host("null") is None
