"""A tab driven by a real websocket client (no browser: viser's own messages, as any page
could send them) cannot create a REST job through "Send to REST" while AUV_API_TOKEN is
set, unless it gives the token; the job service counts what it created."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from planner.contract.scenario import parse_scenario
from server.live.app import Live, build_app
from tests.helpers.live_ws import Tab, until
from tests.helpers.rest import test_settings, tiny

TOKEN = "s3cret-token"


@pytest.fixture
def served(tmp_path):
    live = Live(parse_scenario(tiny()), "127.0.0.1", 0, rest_url="http://127.0.0.1:8000")
    app = build_app(live, test_settings(tmp_path, api_token=TOKEN))
    with TestClient(app) as client:
        yield live, app, client


def test_a_websocket_tab_creates_a_job_only_with_the_token(served):
    live, app, client = served
    tab = Tab(live.server.port, "http://127.0.0.1:8000")  # an accepted page's origin
    try:
        view = until(lambda: next(iter(live.server.views.values()), None), "the tab's view")
        panel = view.panel
        until(lambda: tab.received > 0, "viser's first messages")
        assert panel.token_in.visible  # the tab asks for the token

        tab.update(panel.rest_btn, value=True)  # Send to REST with no token
        refusal = until(lambda: "refused" in panel.rest_md.content
                         and panel.rest_md.content, "the refusal")
        assert "AUV_API_TOKEN" in refusal
        assert app.state.store.list_jobs(10, 0)[1] == 0  # nothing was created

        panel.rest_md.content = ""  # (so the next answer is told from this one)
        tab.update(panel.token_in, value="wrong")  # applied before the click: in order
        tab.update(panel.rest_btn, value=True)
        until(lambda: "refused" in panel.rest_md.content, "the second refusal")
        assert app.state.store.list_jobs(10, 0)[1] == 0

        tab.update(panel.token_in, value=TOKEN)
        tab.update(panel.rest_btn, value=True)
        until(lambda: app.state.store.list_jobs(10, 0)[1] == 1, "the job")
        text = until(lambda: "Job" in panel.rest_md.content and panel.rest_md.content,
                      "the job's status")
        assert "refused" not in text
        assert panel.token_in.value == ""  # kept for the tab, no longer on its page
        r = client.get("/api/jobs", headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200 and r.json()["total"] == 1
    finally:
        tab.close()
