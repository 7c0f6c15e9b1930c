"""A control answers from the moment the page shows it: a tab's panel reaches the page
whole and wired, so a click on Play the instant the button appears starts the run (a
panel sent widget by widget showed Play before its handler was attached, and a quick
click was lost: the run stayed paused). Driven by a real websocket client."""

from __future__ import annotations

import time

from fastapi.testclient import TestClient

import server.live.wiring as wiring
from planner.contract.scenario import parse_scenario
from server.live.app import Live, build_app
from tests.helpers.live_ws import Tab, until
from tests.helpers.rest import test_settings, tiny


def test_play_clicked_the_moment_it_shows_starts_the_run(tmp_path, monkeypatch):
    real = wiring.wire

    def slow_wire(panel):  # a loaded machine: the rest of the panel takes its time
        time.sleep(0.5)
        real(panel)

    monkeypatch.setattr(wiring, "wire", slow_wire)
    live = Live(parse_scenario(tiny()), "127.0.0.1", 0, rest_url="http://127.0.0.1:8000")
    with TestClient(build_app(live, test_settings(tmp_path))) as client:
        tab = Tab(live.server.port, "http://127.0.0.1:8000")
        try:
            uuid = until(lambda: tab.uuid("GuiButtonGroupMessage",
                                          lambda pr: "Play" in pr.get("options", ())),
                         "the Play button", timeout=30)
            tab.send({"type": "GuiUpdateMessage", "uuid": uuid,
                      "updates": {"value": "Play"}})
            until(lambda: any(s["playing"] or s["t"] > 0
                              for s in client.get("/live/sessions").json()),
                  "the run to play", timeout=10)
        finally:
            tab.close()
