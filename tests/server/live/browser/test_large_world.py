"""`serve --scenario archipelago-500m` (1,001 x 1,001 nodes, four times the default
AUV_MAX_GRID_CELLS) serves its live view: the map is drawn, no setting needed; and
'Send to REST' follows its job to the end in the panel."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.helpers.serve import Serve
from tests.server.live.browser.conftest import VIEWPORT, Live


@pytest.fixture(scope="module")
def large_server(sync_api, tmp_path_factory):
    srv = Serve(["--scenario", "archipelago-500m"], drop_env=("AUV_MAX_GRID_CELLS",),
                env={"AUV_DATA_DIR": str(tmp_path_factory.mktemp("data")),
                     "AUV_WORKERS": "1"})
    yield {"base": srv.base, "viser": srv.viser, "proc": srv.proc}
    srv.stop()


def test_the_large_coast_opens_in_the_live_view(browser, large_server):
    ctx = browser.new_context(viewport=VIEWPORT)
    try:
        live = Live(ctx.new_page(), large_server)
        live.page.goto(large_server["viser"])
        m = live.poll(lambda: re.search(r"session ([0-9a-f]{8})",
                                        live.page.inner_text("body")), timeout=120,
                      what="the session")
        live.id = m.group(1)
        assert live.scenario()["name"] == "archipelago-500m"
        assert "could not be opened" not in live.page.inner_text("body")

        def drawn() -> bool:  # water and islands, not a white page
            img = live.pixels().astype(int)
            b = live.canvas_box()
            sub = img[int(b["y"]):int(b["y"] + b["height"]),
                      int(b["x"]):int(b["x"] + b["width"])]
            colours = {tuple(c) for c in (sub[::8, ::8] // 32).reshape(-1, 3)}
            return (np.abs(sub - 255).sum(axis=2) > 60).mean() > 0.4 and len(colours) >= 3
        live.poll(drawn, timeout=120, what="the map drawn")
        live.shot("archipelago-live")
    finally:
        ctx.close()


def test_send_to_rest_shows_the_jobs_end_and_its_results(live):
    live.open()
    live.tab("World")
    live.page.get_by_role("button", name="Send to REST API as batch job").click()
    text = live.poll(lambda: (t := live.page.inner_text("body")) and
                     re.search(r"Job \w+: succeeded \(1/1 runs done\)", t) and t,
                     timeout=180, what="the job's end in the panel")
    assert "results (JSON)" in text and "results (CSV)" in text
    row = re.search(r"mpc-fmcbf\s+reached", text)
    assert row, text[-600:]
