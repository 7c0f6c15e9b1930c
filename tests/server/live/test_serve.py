"""`auv-sandbox serve`'s start-up: the addresses it prints for a LAN, the Host names the
server then answers (no setting needed), and which world `--scenario` names."""

from __future__ import annotations

import pytest

from server.api import middleware
from server.live.cli import banner, default_world, serve_urls


@pytest.fixture
def lan(monkeypatch):
    monkeypatch.setattr(middleware, "machine_addresses",
                        lambda: ["127.0.0.1", "192.0.2.2", "::1", "fd00::2", "fe80::1"])
    monkeypatch.setattr(middleware.socket, "gethostname", lambda: "teacher-pc")


def test_a_wildcard_bind_prints_every_address_a_student_can_type(lan):
    urls = serve_urls("0.0.0.0", 8000)
    assert urls == ["http://127.0.0.1:8000", "http://192.0.2.2:8000", "http://[fd00::2]:8000",
                    "http://teacher-pc:8000"]  # no link-local address (fe80::)
    text = banner(urls, 8080, None)
    assert "http://192.0.2.2:8000/" in text and "live view on port 8080" in text
    assert serve_urls("127.0.0.1", 8000) == ["http://127.0.0.1:8000"]


def test_the_printed_addresses_are_answered(lan):
    hosts = middleware.accepted_hosts("0.0.0.0")
    for name in ("192.0.2.2", "fd00::2", "teacher-pc", "localhost"):
        assert name in hosts
    assert "evil.example" not in hosts
    assert "192.0.2.2" not in middleware.accepted_hosts("127.0.0.1")  # loopback: not LAN


def test_a_bundled_name_is_the_bundled_world_whatever_the_working_directory_holds(
        tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "moving-obstacles").write_text('{"not": "a scenario"}')
    assert default_world("moving-obstacles").name == "moving-obstacles"
    from planner.contract.scenario import dumps_scenario, load_scenario

    (tmp_path / "mine.json").write_text(dumps_scenario(load_scenario("convergence")))
    assert default_world("mine.json").name == "convergence"  # a path is a path


def test_a_wildcard_serve_answers_every_address_it_prints_on_both_ports(tmp_path):
    """A real `serve --host 0.0.0.0`, no AUV_ALLOWED_HOSTS: each address it prints is
    answered by the API and by the live port, and the live port refuses a websocket
    from a page of another site (a real websocket client)."""
    import http.client
    import re
    from urllib.parse import urlsplit

    import httpx
    import viser
    import websockets.sync.client as ws_client
    from websockets.exceptions import InvalidStatus

    from tests.helpers.serve import Serve

    srv = Serve(["--host", "0.0.0.0", "--scenario", "convergence"],
                env={"AUV_DATA_DIR": str(tmp_path), "AUV_WORKERS": "1"},
                drop_env=("AUV_ALLOWED_HOSTS", "AUV_API_TOKEN"))
    try:
        printed = []
        for line in iter(srv.proc.stdout.readline, ""):
            if line.startswith("====="):
                break
            printed += re.findall(r"(http://\S+?)/", line)
        lan = [u for u in printed if urlsplit(u).hostname not in ("127.0.0.1", "localhost")]
        assert lan, printed  # this machine has a network address or at least a name
        assert all(urlsplit(u).port == srv.port for u in lan)
        protocol = [f"viser-v{viser.__version__}"]
        for url in lan:
            netloc = urlsplit(url).netloc
            # the API under the Host a student's browser sends
            r = httpx.get(f"{srv.base}/", headers={"Host": netloc}, timeout=30)
            assert r.status_code == 200 and "live" in r.text, (url, r.status_code)
            # the live view's page and its websocket under that Host and the page's Origin
            live_host = f"{urlsplit(url).hostname}:{srv.viser_port}"
            if ":" in urlsplit(url).hostname:
                live_host = f"[{urlsplit(url).hostname}]:{srv.viser_port}"
            conn = http.client.HTTPConnection("127.0.0.1", srv.viser_port, timeout=30)
            conn.request("GET", "/", headers={"Host": live_host})
            assert conn.getresponse().status == 200, url
            conn.close()
            with ws_client.connect(f"ws://127.0.0.1:{srv.viser_port}", subprotocols=protocol,
                                   additional_headers={"Origin": url},
                                   open_timeout=30) as ws:
                assert len(ws.recv(timeout=30)) > 0, url
        first_ip = next((u for u in lan if re.match(r"http://\d", u)), None)
        if first_ip:  # a student's own connection to that address
            assert httpx.get(f"{first_ip}/api/health", timeout=30).status_code == 200
        with pytest.raises(InvalidStatus) as exc:
            ws_client.connect(f"ws://127.0.0.1:{srv.viser_port}", subprotocols=protocol,
                              additional_headers={"Origin": "http://evil.example"},
                              open_timeout=30)
        assert exc.value.response.status_code == 403
        r = httpx.get(f"{srv.base}/", headers={"Host": "evil.example"}, timeout=30)
        assert r.status_code == 421
    finally:
        srv.stop()
