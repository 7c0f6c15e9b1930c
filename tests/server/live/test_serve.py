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
