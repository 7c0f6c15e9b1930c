"""A tab driven by a real websocket client (no browser: viser's own messages, as any page
could send them) cannot create a REST job through "Send to REST" while AUV_API_TOKEN is
set, unless it gives the token; the job service counts what it created."""

from __future__ import annotations

import threading
import time

import msgspec.msgpack
import pytest
import viser
import websockets.sync.client as ws_client
from fastapi.testclient import TestClient
from websockets.exceptions import ConnectionClosed

from planner.contract.scenario import parse_scenario
from server.live.app import Live, build_app
from tests.helpers.rest import test_settings, tiny

PROTOCOL = f"viser-v{viser.__version__}"
TOKEN = "s3cret-token"


def _until(fn, what: str, timeout: float = 60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = fn()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class Tab:
    """A websocket on the live port that reads everything the server sends (so its
    buffers never fill) and sends what viser's page sends: its camera, then GUI updates
    by a handle's id."""

    def __init__(self, port: int, origin: str):
        self.ws = ws_client.connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL],
                                    additional_headers={"Origin": origin}, open_timeout=30)
        self.received = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        # viser counts a client as connected at its first camera message (the page's)
        self.send({"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
                   "position": (0.0, 0.0, 100.0), "fov": 0.8, "near": 0.1, "far": 1e4,
                   "image_height": 850, "image_width": 1000, "look_at": (0.0, 0.0, 0.0),
                   "up_direction": (0.0, 0.0, 1.0)})

    def _read(self) -> None:
        try:
            while True:
                self.ws.recv()
                self.received += 1
        except (ConnectionClosed, OSError):
            return

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def update(self, handle, **updates) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": updates})

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=10)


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
        view = _until(lambda: next(iter(live.server.views.values()), None), "the tab's view")
        panel = view.panel
        _until(lambda: tab.received > 0, "viser's first messages")
        assert panel.token_in.visible  # the tab asks for the token

        tab.update(panel.rest_btn, value=True)  # Send to REST with no token
        refusal = _until(lambda: "refused" in panel.rest_md.content
                         and panel.rest_md.content, "the refusal")
        assert "AUV_API_TOKEN" in refusal
        assert app.state.store.list_jobs(10, 0)[1] == 0  # nothing was created

        panel.rest_md.content = ""  # (so the next answer is told from this one)
        tab.update(panel.token_in, value="wrong")  # applied before the click: in order
        tab.update(panel.rest_btn, value=True)
        _until(lambda: "refused" in panel.rest_md.content, "the second refusal")
        assert app.state.store.list_jobs(10, 0)[1] == 0

        tab.update(panel.token_in, value=TOKEN)
        tab.update(panel.rest_btn, value=True)
        _until(lambda: app.state.store.list_jobs(10, 0)[1] == 1, "the job")
        text = _until(lambda: "Job" in panel.rest_md.content and panel.rest_md.content,
                      "the job's status")
        assert "refused" not in text
        assert panel.token_in.value == ""  # kept for the tab, no longer on its page
        r = client.get("/api/jobs", headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200 and r.json()["total"] == 1
    finally:
        tab.close()
