"""A real `auv-sandbox serve` on free loopback ports and Debian's headless Chromium.

Skips (with the reason) when /usr/bin/chromium or playwright is missing. Screenshots go
to artifacts/screenshots/ (repo-relative)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.helpers.rest import free_port

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parents[4]
SHOTS = ROOT / "artifacts" / "screenshots"
VIEWPORT = {"width": 1400, "height": 850}


@pytest.fixture(scope="session")
def sync_api():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} not installed (apt-get install -y chromium)")
    try:
        from playwright import sync_api
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright)")
    return sync_api


@pytest.fixture(scope="session")
def server(sync_api, tmp_path_factory):
    port, vport = free_port(), free_port()
    env = {**os.environ, "AUV_DATA_DIR": str(tmp_path_factory.mktemp("data")),
           "AUV_WORKERS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner", "serve", "--scenario", "moving-obstacles",
         "--port", str(port), "--viser-port", str(vport)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    deadline = time.time() + 60
    line = ""
    while time.time() < deadline:
        line = proc.stdout.readline()
        if "AUV sandbox: open" in line or (not line and proc.poll() is not None):
            break
    m = re.search(r"live view on port (\d+)", line)
    if not m:
        proc.kill()
        pytest.fail(f"serve did not start: {line!r}")
    base = f"http://127.0.0.1:{port}"
    yield {"base": base, "viser": f"http://127.0.0.1:{m.group(1)}/", "proc": proc}
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope="session")
def browser(sync_api, server):
    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


class Live:
    """One tab on the live view, with world <-> pixel mapping of the top-down camera."""

    def __init__(self, page, server):
        self.page, self.server = page, server
        self.api = httpx.Client(base_url=server["base"], timeout=10.0)
        self.id = None

    def open(self, url=None):
        self.page.goto(url or self.server["viser"])
        self.page.wait_for_selector("canvas", timeout=30_000)
        deadline = time.time() + 30
        while time.time() < deadline:
            m = re.search(r"session ([0-9a-f]{8})", self.page.inner_text("body"))
            if m:
                self.id = m.group(1)
                break
            time.sleep(0.2)
        assert self.id, "the page shows no session id"
        self.wait_rendered()
        return self

    def scenario(self):
        r = self.api.get(f"/live/sessions/{self.id}/scenario")
        r.raise_for_status()
        return r.json()

    def state(self):
        return self.api.get(f"/live/sessions/{self.id}/state").json()

    def canvas_box(self):
        return self.page.locator("canvas").first.bounding_box()

    def to_px(self, x, y):
        """Screen pixel of world (x, y): the camera spans max(H, W/1.25) * 1.06 m
        vertically, centred on the map (see server/live/camera.py, Camera._goal)."""
        sc = self.scenario()
        W, H = sc["map"]["width"], sc["map"]["height"]
        box = self.canvas_box()
        k = box["height"] / (max(H, W / 1.25) * 1.06)
        return (box["x"] + box["width"] / 2 + (x - W / 2) * k,
                box["y"] + box["height"] / 2 - (y - H / 2) * k)

    def pixels(self):
        from io import BytesIO

        from PIL import Image

        png = self.page.screenshot()
        return np.asarray(Image.open(BytesIO(png)).convert("RGB"))

    def wait_rendered(self, timeout=40.0):
        """Poll until the map image has loaded: many coloured (not white) pixels in the
        map area and the red goal marker visible."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            img = self.pixels()
            box = self.canvas_box()
            sub = img[int(box["y"]):int(box["y"] + box["height"]),
                      int(box["x"]):int(box["x"] + box["width"])].astype(int)
            coloured = (np.abs(sub - 255).sum(axis=2) > 60).mean()
            red = ((sub[..., 0] > 180) & (sub[..., 1] < 90) & (sub[..., 2] < 90)).sum()
            if coloured > 0.4 and red > 30:
                return img
            time.sleep(0.3)
        raise AssertionError("the map never rendered")

    def shot(self, name):
        self.page.screenshot(path=str(SHOTS / f"{name}.png"))

    def tab(self, name):
        self.page.get_by_role("tab", name=name).click()

    def select(self, label, option):
        self.page.get_by_role("combobox", name=label).click()
        self.page.get_by_role("option", name=option, exact=True).click()

    def poll(self, fn, timeout=20.0, what="condition"):
        deadline = time.time() + timeout
        last = None
        while time.time() < deadline:
            last = fn()
            if last:
                return last
            time.sleep(0.2)
        raise AssertionError(f"timed out waiting for {what}; last: {last!r}")


@pytest.fixture
def live(browser, server):
    ctx = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = ctx.new_page()
    lv = Live(page, server)
    yield lv
    ctx.close()
