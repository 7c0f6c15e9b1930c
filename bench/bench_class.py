"""Capacity of one `auv-sandbox serve` for a class, in headless Chromium (software WebGL,
the live view at the address the landing page gives such a browser: half resolution):

- followers: one presenter tab plays `moving-obstacles` at 1x with the barrier layer on,
  and `--followers` tabs follow it (read-only, one simulation for all); each follower's
  page frames/s (`requestAnimationFrame` callbacks counted in the page, all tabs at once)
  and its pointer answer (from a `pointerdown` on its "Follow the presenter's camera"
  switch to the page showing the server's answer, the camera line of its panel);
  targets: every tab >= 15 frames/s, pointer < 150 ms;
- students: `--students` independent tabs, each its own session playing at 1x; each
  page's frames/s over one window, and each simulation's simulated seconds per wall second
  over its own stretch of play (sampled twice a second: a run stops at its goal, and
  starting many sluggish tabs takes longer than a run); targets: every tab >= 5
  frames/s, every simulation >= 1x (0.95 allows for the samples' edges);
- the server's memory per session (RSS with the students' sessions open, less before).

    python bench/bench_class.py [--followers 30] [--students 30] [--seconds 10]
        [--clicks 2] [--tabs-per-browser 10] [--part followers|students|both]

Tabs are spread over browsers of `--tabs-per-browser` tabs each (a class's students have
a browser each; one browser's GPU process draws every WebGL canvas of its tabs). Prints
the figures, then one JSON line (the last) with at least {"followers": {"tabs",
"fps_median", "fps_min", "pointer_ms_median"}, "students": {"tabs", "fps_median",
"fps_min", "realtime_min"}, "load_average"}. It saturates a 2-core machine: run it alone.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.bench_live import COUNT_FRAMES, WATCH_ANSWER  # noqa: E402
from tests.helpers.serve import Serve  # noqa: E402
from tests.helpers.wait import until  # noqa: E402
from tests.server.live.browser.conftest import ARGS, CHROMIUM, VIEWPORT  # noqa: E402


def start_server(max_sessions: int) -> Serve:
    return Serve(["--scenario", "moving-obstacles", "--max-sessions", str(max_sessions)],
                 env={"AUV_DATA_DIR": tempfile.mkdtemp(prefix="auv-bench-"),
                      "AUV_WORKERS": "1"})


def landing_src(browser, port: int, vport: int, query: str = "") -> str:
    """The live view's address the landing page's frame opens for this browser (software
    WebGL: half resolution), for a landing URL with `query` (?follow=..., ...)."""
    probe = browser.new_context(viewport=VIEWPORT)
    probe.route(f"http://127.0.0.1:{vport}/**", lambda route: route.abort())
    lp = probe.new_page()
    lp.goto(f"http://127.0.0.1:{port}/{query}")
    lp.wait_for_function("() => document.getElementById('live').src")
    src = lp.get_attribute("#live", "src")
    probe.close()
    return src


class Tabs:
    """Pages spread over several browsers."""

    def __init__(self, pw, per_browser: int):
        self.pw, self.per = pw, per_browser
        self.browsers: list = []
        self.pages: list = []

    def new(self, url: str):
        if not self.browsers or len(self.pages) % self.per == 0:
            self.browsers.append(self.pw.chromium.launch(executable_path=CHROMIUM,
                                                          args=ARGS))
        page = self.browsers[-1].new_context(viewport=VIEWPORT).new_page()
        page.goto(url, wait_until="domcontentloaded")
        self.pages.append(page)
        return page

    def close(self) -> None:
        for b in self.browsers:
            b.close()


def fps_all(pages: list, seconds: float) -> list[float]:
    """Every page's requestAnimationFrame callbacks a second, counted at the same time."""
    for p in pages:
        p.evaluate(COUNT_FRAMES)
    t0 = time.perf_counter()
    time.sleep(seconds)
    counts = [p.evaluate("() => window.__frames") for p in pages]
    dt = time.perf_counter() - t0
    return [n / dt for n in counts]


def wait_all(what: str, cond, timeout: float = 300.0):
    return until(cond, what, timeout, interval=0.5, error=SystemExit)


class Sampler:
    """Every session's simulated time, sampled twice a second from before the first Play
    until stopped: a simulation's speed is its simulated seconds over the wall seconds of
    its stretch of play (from the first sample that finds it playing to the last), for
    each run that played at least `min_span` s (a run stops at its goal; starting thirty
    sluggish tabs one by one takes longer than a run, so no one window covers them all)."""

    min_span = 5.0

    def __init__(self, port: int):
        self.api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        self.samples: dict[str, list[tuple[float, float]]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            now = time.perf_counter()
            for s in self.api.get("/live/sessions").json():
                if s["playing"]:
                    self.samples.setdefault(s["id"], []).append((now, s["t"]))

    def stop(self) -> list[float]:
        self._stop.set()
        self._thread.join(timeout=60)
        out = []
        for pts in self.samples.values():
            (w0, t0), (w1, t1) = pts[0], pts[-1]
            if w1 - w0 >= self.min_span:
                out.append((t1 - t0) / (w1 - w0))
        return out


def summary(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def followers_part(pw, args, port, vport, api) -> dict:
    tabs = Tabs(pw, args.tabs_per_browser)
    try:
        b0 = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        tabs.browsers.insert(0, b0)
        url = landing_src(b0, port, vport)
        teacher = b0.new_context(viewport=VIEWPORT).new_page()
        teacher.goto(url)
        sid = wait_all("the presenter's session",
                       lambda: [s["id"] for s in api.get("/live/sessions").json()])[0]
        teacher.get_by_role("tab", name="Run").wait_for(timeout=120_000)
        furl = landing_src(b0, port, vport, f"?follow={sid}")
        pages = [tabs.new(furl) for _ in range(args.followers)]
        for p in pages:
            p.get_by_role("checkbox", name="Follow the presenter's camera").wait_for(
                timeout=300_000)
        wait_all("the followers", lambda: api.get("/live/stats").json()["views"]
                 >= args.followers + 1)
        sampler = Sampler(port)
        teacher.get_by_role("button", name="Play").click()
        time.sleep(3.0)
        st0, t0 = api.get("/live/stats").json(), time.perf_counter()
        fps = fps_all(pages + [teacher], args.seconds)
        st1, s1, t1 = api.get("/live/stats").json(), api.get("/live/sessions").json(), \
            time.perf_counter()
        speeds = sampler.stop()  # the run's own stretch of play (it stops at its goal)
        sim = min(speeds) if speeds else float("nan")
        ms = []
        for p in pages:
            for _ in range(args.clicks):
                box = p.get_by_role("checkbox", name="Follow the presenter's camera"
                                    ).bounding_box()
                want = "whole map" if "presenter's." in p.inner_text("body") else \
                    "Camera: the presenter's."
                p.evaluate(WATCH_ANSWER, want)
                p.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
                p.wait_for_function("() => window.__answer !== null", timeout=10_000)
                v = p.evaluate("() => window.__answer")
                if v >= 0:
                    ms.append(v)
        f = fps[:-1]
        return {"tabs": len(pages), "fps_median": statistics.median(f), "fps_min": min(f),
                "fps_max": max(f), "presenter_fps": fps[-1],
                "pointer_ms_median": statistics.median(ms) if ms else float("nan"),
                "pointer_ms_p90": sorted(ms)[int(0.9 * (len(ms) - 1))] if ms else
                float("nan"), "pointer_answers": len(ms),
                "sessions": len(s1), "sim_speed": sim,
                "server_ticks_per_s": (st1["ticks"] - st0["ticks"]) / (t1 - t0),
                "render_tick_cpu_ms": st1["render_tick_cpu_ms"]}
    finally:
        tabs.close()


def students_part(pw, args, port, vport, api) -> dict:
    tabs = Tabs(pw, args.tabs_per_browser)
    try:
        base_rss = api.get("/live/stats").json()["rss_mb"]
        b0 = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        url = landing_src(b0, port, vport)
        b0.close()
        pages = [tabs.new(url) for _ in range(args.students)]
        for p in pages:
            p.get_by_role("button", name="Play").wait_for(timeout=300_000)
        wait_all("the sessions", lambda: len(api.get("/live/sessions").json())
                 >= args.students)
        time.sleep(2.0)
        rss_open = api.get("/live/stats").json()["rss_mb"]
        sampler = Sampler(port)
        for p in pages:
            p.get_by_role("button", name="Play").click()
        # every session started (a click on a page that is slow to answer is repeated;
        # a run that already ended, at its goal, is not started again)
        end = time.time() + 300
        while time.time() < end:
            ss = api.get("/live/sessions").json()
            idle = {s["id"] for s in ss if not s["playing"] and s["t"] == 0}
            if not idle:
                break
            for p in pages:
                m = re.search(r"session ([0-9a-f]{8})", p.inner_text("body"))
                if m and m.group(1) in idle:
                    p.get_by_role("button", name="Play").click()
            time.sleep(2.0)
        time.sleep(3.0)
        fps = fps_all(pages, args.seconds)
        speeds = sampler.stop()
        s1 = api.get("/live/sessions").json()
        st = api.get("/live/stats").json()
        return {"tabs": len(pages), "fps_median": statistics.median(fps), "fps_min": min(fps),
                "fps_max": max(fps), "realtime_min": min(speeds) if speeds else float("nan"),
                "realtime_median": statistics.median(speeds) if speeds else float("nan"),
                "playing": len(speeds), "sessions": len(s1),
                "realtime_window_s": sampler.min_span,
                "rss_mb_before": base_rss, "rss_mb_open": rss_open,
                "rss_mb_playing": st["rss_mb"],
                "mb_per_session": (rss_open - base_rss) / max(len(s1), 1),
                "mb_per_session_playing": (st["rss_mb"] - base_rss) / max(len(s1), 1),
                "render_tick_cpu_ms": st["render_tick_cpu_ms"]}
    finally:
        tabs.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--followers", type=int, default=30)
    ap.add_argument("--students", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--clicks", type=int, default=2, help="pointer answers per follower")
    ap.add_argument("--tabs-per-browser", type=int, default=10)
    ap.add_argument("--part", choices=("followers", "students", "both"), default="both")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    out: dict = {}
    loads = [os.getloadavg()[0]]
    srv = start_server(max(args.students, 1) + 10)
    port, vport = srv.port, srv.viser_port
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
    try:
        wait_all("the kernels", lambda: api.get("/live/kernels").json()["ready"], 900)
        with sync_playwright() as pw:
            if args.part in ("followers", "both"):
                out["followers"] = followers_part(pw, args, port, vport, api)
                loads.append(os.getloadavg()[0])
                f = out["followers"]
                print(f"followers: {f['tabs']} tabs on one session playing at 1x: page "
                      f"frames/s median {f['fps_median']:.1f}, min {f['fps_min']:.1f} "
                      f"(target >= 15), presenter {f['presenter_fps']:.1f}; pointer "
                      f"median {f['pointer_ms_median']:.0f} ms, p90 "
                      f"{f['pointer_ms_p90']:.0f} ms over {f['pointer_answers']} answers "
                      f"(target < 150); {f['sessions']} session(s), the run at "
                      f"{f['sim_speed']:.2f}x; server {f['server_ticks_per_s']:.0f} "
                      f"render ticks/s, {f['render_tick_cpu_ms']:.2f} ms CPU a tick; "
                      f"load {loads[-1]:.1f}", flush=True)
            if args.part in ("students", "both"):
                out["students"] = students_part(pw, args, port, vport, api)
                loads.append(os.getloadavg()[0])
                s = out["students"]
                print(f"students: {s['tabs']} sessions each playing at 1x: page frames/s "
                      f"median {s['fps_median']:.1f}, min {s['fps_min']:.1f} (target >= 5); "
                      f"simulated s per wall s min {s['realtime_min']:.2f}, median "
                      f"{s['realtime_median']:.2f} over the {s['playing']} runs that played >= "
                      f"{s['realtime_window_s']:.0f} s (target "
                      f">= 1x); server RSS {s['rss_mb_before']:.0f} MB before, "
                      f"{s['rss_mb_open']:.0f} MB with {s['sessions']} sessions open = "
                      f"{s['mb_per_session']:.1f} MB a session "
                      f"({s['mb_per_session_playing']:.1f} MB playing); load "
                      f"{loads[-1]:.1f}", flush=True)
    finally:
        srv.stop()
    out["load_average"] = max(loads)
    out["load_averages"] = loads
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
