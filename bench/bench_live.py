"""Benchmark of the live view: frames per second sent while `moving-obstacles` runs with
the barrier field layer on (target >= 20), the latency of GET /api/scenarios meanwhile,
and the server's memory with 10 live sessions open (target < 100 MB a session).

    python bench/bench_live.py [--seconds 10] [--sessions 10]

Starts `auv-sandbox serve` on free loopback ports and drives it with Debian's headless
Chromium (Playwright), one tab per session; prints the figures and a JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # to reuse the test helpers' launch flags
from tests.browser.conftest import ARGS, CHROMIUM, VIEWPORT, free_port  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--sessions", type=int, default=10)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    port, vport = free_port(), free_port()
    data = tempfile.mkdtemp(prefix="auv-bench-")
    env = {**os.environ, "AUV_DATA_DIR": data, "AUV_WORKERS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "planner", "serve", "--scenario",
                             "moving-obstacles", "--port", str(port), "--viser-port",
                             str(vport), "--max-sessions", str(args.sessions + 2)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=ROOT)
    line = ""
    while "AUV sandbox: open" not in line:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            raise SystemExit("serve did not start")
    vp = re.search(r"live view on port (\d+)", line).group(1)
    viser_url = f"http://127.0.0.1:{vp}/"
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0)
    out: dict[str, float] = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            base_rss = api.get("/live/stats").json()["rss_mb"]
            ctx = browser.new_context(viewport=VIEWPORT)
            page = ctx.new_page()
            page.goto(viser_url)
            page.wait_for_selector("canvas", timeout=30_000)
            while api.get("/live/stats").json()["sessions"] < 1:
                time.sleep(0.2)
            page.get_by_role("tab", name="Run").click()  # field layer: barrier h (default)
            page.get_by_role("button", name="Play").click()
            time.sleep(2.0)  # past the first field computation
            lat: list[float] = []
            stop = threading.Event()

            def poll_api() -> None:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    api.get("/api/scenarios").raise_for_status()
                    lat.append((time.perf_counter() - t0) * 1e3)
                    time.sleep(0.05)

            th = threading.Thread(target=poll_api)
            f0, t0 = api.get("/live/stats").json()["frames_sent"], time.perf_counter()
            th.start()
            time.sleep(args.seconds)
            f1, t1 = api.get("/live/stats").json()["frames_sent"], time.perf_counter()
            stop.set()
            th.join()
            out["fps"] = (f1 - f0) / (t1 - t0)
            lat.sort()
            out["api_latency_ms_median"] = statistics.median(lat)
            out["api_latency_ms_p95"] = lat[int(0.95 * (len(lat) - 1))]
            out["api_latency_ms_max"] = lat[-1]
            out["api_requests"] = len(lat)
            page.get_by_role("button", name="Pause").click()
            print(json.dumps(out), flush=True)

            pages = [page]
            for _ in range(args.sessions - 1):
                c = browser.new_context(viewport=VIEWPORT)
                pg = c.new_page()
                pg.goto(viser_url, wait_until="domcontentloaded")
                pages.append(pg)
            deadline = time.time() + 120  # software WebGL: ten tabs load slowly on 2 cores
            while api.get("/live/stats").json()["sessions"] < args.sessions and \
                    time.time() < deadline:
                time.sleep(0.5)
            time.sleep(3.0)
            st = api.get("/live/stats").json()
            out["sessions"] = st["sessions"]
            out["rss_mb_no_session"] = base_rss
            out["rss_mb_with_sessions"] = st["rss_mb"]
            out["mb_per_session"] = (st["rss_mb"] - base_rss) / max(st["sessions"], 1)
            browser.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
    print(f"frames sent per second (moving-obstacles, field layer h, 1x): {out['fps']:.1f} "
          f"(target >= 20)")
    print(f"GET /api/scenarios meanwhile: median {out['api_latency_ms_median']:.1f} ms, "
          f"p95 {out['api_latency_ms_p95']:.1f} ms, max {out['api_latency_ms_max']:.1f} ms "
          f"over {out['api_requests']} requests")
    print(f"server RSS: {out['rss_mb_no_session']:.0f} MB idle, "
          f"{out['rss_mb_with_sessions']:.0f} MB with {out['sessions']} sessions = "
          f"{out['mb_per_session']:.1f} MB a session (target < 100)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
