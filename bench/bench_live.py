"""Benchmark of the live view while `moving-obstacles` plays with the barrier field layer
on, as a person sees it in headless Chromium:

- page frames/s: `requestAnimationFrame` callbacks counted inside the page (target >= 20),
  with the Run tab (plot and readouts) open and with the World tab open;
- pointer latency: from a `pointerdown` on the map (Select tool: an obstacle, then open
  water, alternately) to the page showing the server's answer (the selection text);
  target < 150 ms;
- frames sent by the server per second, the latency of GET /api/scenarios meanwhile,
  and (with --sessions N > 1) the server's memory with N live sessions open.

    python bench/bench_live.py [--seconds 10] [--clicks 12] [--sessions 10]

Starts `auv-sandbox serve` on free loopback ports and drives it with Debian's headless
Chromium (Playwright); prints the figures and a JSON line.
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

COUNT_FRAMES = """() => { window.__frames = 0; if (window.__counting) return;
  window.__counting = true;
  const f = () => { window.__frames++; requestAnimationFrame(f); };
  requestAnimationFrame(f); }"""

# time from a pointerdown to the first animation frame whose page text holds `want`,
# left in window.__answer (-1 after 5 s without it)
WATCH_ANSWER = """(want) => { window.__answer = null; let t0 = null;
  document.addEventListener('pointerdown', () => { t0 = performance.now(); },
                            {capture: true, once: true});
  const deadline = performance.now() + 5000;
  const poll = () => {
    if (t0 !== null && document.body.textContent.includes(want)) {
      window.__answer = performance.now() - t0; return; }
    if (performance.now() > deadline) { window.__answer = -1; return; }
    requestAnimationFrame(poll); };
  requestAnimationFrame(poll); }"""


def page_fps(page, seconds: float) -> float:
    page.evaluate(COUNT_FRAMES)
    t0 = time.perf_counter()
    page.wait_for_timeout(seconds * 1000)
    n = page.evaluate("() => window.__frames")
    return n / (time.perf_counter() - t0)


def to_px(page, x: float, y: float, W: float = 100.0, H: float = 100.0):
    box = page.locator("canvas").first.bounding_box()
    k = box["height"] / (max(H, W / 1.25) * 1.06)
    return (box["x"] + box["width"] / 2 + (x - W / 2) * k,
            box["y"] + box["height"] / 2 - (y - H / 2) * k)


def pointer_latencies(page, clicks: int) -> list[float]:
    # moving-obstacles: obstacles[1] is the static box (30..42, 12..20)
    targets = [((36.0, 16.0), "obstacles[1]"), ((10.0, 60.0), "Nothing selected")]
    out = []
    for k in range(clicks):
        (x, y), want = targets[k % 2]
        page.evaluate(WATCH_ANSWER, want)
        page.mouse.click(*to_px(page, x, y))
        page.wait_for_function("() => window.__answer !== null", timeout=10_000)
        ms = page.evaluate("() => window.__answer")
        if ms >= 0:
            out.append(ms)
        page.wait_for_timeout(150)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--clicks", type=int, default=12)
    ap.add_argument("--fps", type=float, default=None,
                    help="serve --fps (map updates per second; default: serve's)")
    ap.add_argument("--sessions", type=int, default=10,
                    help="open this many tabs to measure memory (1: skip)")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    port, vport = free_port(), free_port()
    data = tempfile.mkdtemp(prefix="auv-bench-")
    env = {**os.environ, "AUV_DATA_DIR": data, "AUV_WORKERS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "planner", "serve", "--scenario",
                             "moving-obstacles", "--port", str(port), "--viser-port",
                             str(vport), "--max-sessions", str(args.sessions + 2)]
                            + ([] if args.fps is None else ["--fps", str(args.fps)]),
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
            page.wait_for_timeout(3000)  # past the first render (software WebGL)
            out["page_fps_paused"] = page_fps(page, 3.0)
            page.get_by_role("tab", name="Run").click()  # field layer: barrier h (default)
            page.get_by_role("button", name="Play").click()
            page.wait_for_timeout(2000)  # past the first field computation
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
            out["page_fps_playing_run_tab"] = page_fps(page, args.seconds)
            f1, t1 = api.get("/live/stats").json()["frames_sent"], time.perf_counter()
            stop.set()
            th.join()
            out["fps"] = (f1 - f0) / (t1 - t0)
            lat.sort()
            out["api_latency_ms_median"] = statistics.median(lat)
            out["api_latency_ms_p95"] = lat[int(0.95 * (len(lat) - 1))]
            page.get_by_role("tab", name="World").click()
            out["page_fps_playing_world_tab"] = page_fps(page, args.seconds / 2)
            ms = sorted(pointer_latencies(page, args.clicks))
            out["pointer_answers"] = len(ms)
            out["pointer_ms_median"] = statistics.median(ms) if ms else float("nan")
            out["pointer_ms_p90"] = ms[int(0.9 * (len(ms) - 1))] if ms else float("nan")
            out["still_playing"] = api.get("/live/stats").json()["sessions"] == 1 and \
                bool(api.get("/live/sessions").json()[0]["playing"])
            page.get_by_role("tab", name="Run").click()
            page.get_by_role("button", name="Pause").click()
            print(json.dumps(out), flush=True)

            if args.sessions > 1:
                for _ in range(args.sessions - 1):
                    c = browser.new_context(viewport=VIEWPORT)
                    c.new_page().goto(viser_url, wait_until="domcontentloaded")
                deadline = time.time() + 120  # ten tabs load slowly on 2 cores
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
    print(f"page frames/s (requestAnimationFrame), moving-obstacles playing at 1x with the "
          f"field layer h: {out['page_fps_playing_run_tab']:.1f} with the Run tab open, "
          f"{out['page_fps_playing_world_tab']:.1f} with the World tab open, "
          f"{out['page_fps_paused']:.1f} paused (target >= 20)")
    print(f"pointer answers while playing: median {out['pointer_ms_median']:.0f} ms, "
          f"p90 {out['pointer_ms_p90']:.0f} ms over {out['pointer_answers']} of "
          f"{args.clicks} clicks (target < 150)")
    print(f"frames sent by the server per second: {out['fps']:.1f}; GET /api/scenarios "
          f"meanwhile: median {out['api_latency_ms_median']:.1f} ms, "
          f"p95 {out['api_latency_ms_p95']:.1f} ms")
    if "sessions" in out:
        print(f"server RSS: {out['rss_mb_no_session']:.0f} MB idle, "
              f"{out['rss_mb_with_sessions']:.0f} MB with {out['sessions']} sessions = "
              f"{out['mb_per_session']:.1f} MB a session (target < 100)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
