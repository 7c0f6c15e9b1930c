"""While the kernels compile (a fresh machine), the server says so: `GET /live/kernels`
(what the landing page's header shows) and a notice on a tab that opens meanwhile, read
by a real websocket client from what the server sent it; the tab runs on the reference."""

from __future__ import annotations

import sys

import numba  # noqa: F401  (numba fixes its cache at import: NUMBA_CACHE_DIR below moves
import pytest  # only the stamps the warm-up looks for)
from fastapi.testclient import TestClient

from planner import kernels
from planner.contract.scenario import parse_scenario
from server.live.app import Live, build_app
from server.warmup import Warmup
from tests.helpers.live_ws import Tab, until
from tests.helpers.rest import test_settings, tiny


@pytest.fixture
def compiling(tmp_path, monkeypatch):
    """A warm-up whose compile child never finishes (until stopped): no group is ready."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    (tmp_path / "numba").mkdir()
    before = kernels.mode()
    w = Warmup([sys.executable, "-c", "import time; time.sleep(600)"]).start()
    yield w
    w.stop()
    kernels.set_mode(before)


def test_a_tab_opened_while_the_kernels_compile_is_told_so(tmp_path, compiling):
    live = Live(parse_scenario(tiny()), "127.0.0.1", 0, rest_url="http://127.0.0.1:8000",
                warmup=compiling)
    with TestClient(build_app(live, test_settings(tmp_path))) as client:
        st = client.get("/live/kernels").json()
        assert st["ready"] is False and st["compiling"] is True
        assert st["pending"] == list(kernels.GROUPS)
        assert "reference code" in st["text"] and "same results" in st["text"]
        tab = Tab(live.server.port, "http://127.0.0.1:8000")
        try:
            until(lambda: tab.saw("Preparing the fast kernels"), "the tab's notice")
            assert tab.saw("Runs use the reference code meanwhile")
            view = next(iter(live.server.views.values()))
            assert kernels.ready_groups() == []  # nothing compiled may be used
            view.session.runs.step_once()  # so a step runs on the reference code
            assert view.session.frame().steps == 1
            planner = view.session.runs.main.sim.planner
            assert list(planner._evaluators) == ["numpy"]  # the MPC's numpy search
        finally:
            tab.close()
