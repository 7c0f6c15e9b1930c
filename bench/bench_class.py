"""Capacity of one `auv-sandbox serve` for a class, in headless Chromium (software WebGL,
the live view at the address the landing page gives such a browser: half resolution):

- followers: one presenter tab plays `moving-obstacles` at 1x with the barrier layer on,
  and `--followers` tabs follow it (read-only, one simulation for all) in the view the
  follow link gives this browser: the light view (static/follow.html, a 2D canvas) on
  software WebGL, the full one with `--full-followers`; each follower's
  page frames/s (`requestAnimationFrame` callbacks counted in the page, all tabs at once)
  and its pointer answer (from a `pointerdown` on its "Follow the presenter's camera"
  switch to the page showing the answer, the camera line of its panel: the full view's
  comes from the server, the light view answers on the page);
  targets: every tab >= 15 frames/s, pointer < 150 ms;
- students: `--students` independent tabs, each its own session playing at 1x; each
  page's frames/s over one window, and each simulation's simulated seconds per wall second
  over its own stretch of play (sampled twice a second: a run stops at its goal, and
  starting many sluggish tabs takes longer than a run); targets: every tab >= 5
  frames/s, every simulation >= 1x (0.95 allows for the samples' edges);
- the server's memory per session (RSS with the students' sessions open, less before).

    python bench/bench_class.py [--followers 30] [--students 30] [--seconds 10]
        [--clicks 2] [--tabs-per-browser 10] [--part followers|students|both]
        [--browser-tabs N] [--full-followers]

With `--browser-tabs N` only N of the tabs (of each part) are Chromium pages; the others
are protocol clients: real websockets that read and decode everything the server sends,
as a page does, and answer as a page does (Play, the follow switch), but draw nothing. The
server then serves the whole class while the machine draws N tabs: a class's own devices
draw their tabs, so this isolates what the server gives each tab (`"protocol"`: vehicle
updates a second, the pointer's answer over the wire) from what one machine can draw for
thirty (the default, every tab a browser: the issue's measurement).

Tabs are spread over browsers of `--tabs-per-browser` tabs each (a class's students have
a browser each; one browser's GPU process draws every WebGL canvas of its tabs). Prints
the figures, then one JSON line (the last) with at least {"followers": {"tabs",
"fps_median", "fps_min", "pointer_ms_median"}, "students": {"tabs", "fps_median",
"fps_min", "realtime_min"}, "load_average"}. It saturates a 2-core machine: run it alone.
"""

from __future__ import annotations

import argparse
import bisect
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
import msgspec.msgpack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from bench.bench_live import COUNT_FRAMES, WATCH_ANSWER  # noqa: E402
from tests.helpers.live_ws import Tab  # noqa: E402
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
    return f"http://127.0.0.1:{port}{src}" if src.startswith("/") else src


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


def light_draws(page) -> int:
    """How many times a light follow page has redrawn its map (0 for the full view)."""
    return page.evaluate("() => window.__lite ? window.__lite.draws : 0")


def wait_all(what: str, cond, timeout: float = 300.0):
    return until(cond, what, timeout, interval=0.5, error=SystemExit)


class Sampler:
    """Every session's simulated time, sampled twice a second from before the first Play
    until stopped: a simulation's speed is its simulated seconds over the wall seconds of
    its stretch of play (from the first sample that finds it playing to the last), for
    each run that played at least `min_span` s (a run stops at its goal; starting thirty
    sluggish tabs one by one takes longer than a run, so no one window covers them all).
    The speed is read on the server's own clock: with each sample its `behind_s` (GET
    /live/sessions: how long the next step is overdue), so the wall time of a stretch is
    its simulated time plus how much further behind the run fell (timed by our requests,
    a slow first answer of a loaded server read as a slow simulation). `behind()` is
    each session's largest `behind_s` after its first `settle` s of play."""

    min_span = 5.0
    settle = 2.0

    def __init__(self, port: int):
        self.api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        self.samples: dict[str, list[tuple[float, float, float]]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            now = time.perf_counter()
            for s in self.api.get("/live/sessions").json():
                if s["playing"]:
                    self.samples.setdefault(s["id"], []).append(
                        (now, s["t"], s.get("behind_s") or 0.0))

    def stop(self) -> list[float]:
        self._stop.set()
        self._thread.join(timeout=60)
        out = []
        for pts in self.samples.values():
            (w0, t0, b0), (w1, t1, b1) = pts[0], pts[-1]
            if w1 - w0 >= self.min_span and t1 > t0:  # at 1x: server wall = dt + db
                out.append((t1 - t0) / (t1 - t0 + b1 - b0))
        return out

    def behind(self) -> list[float]:
        """Each session's largest `behind_s` after its first `settle` s of play (s)."""
        return [max(b for w, _, b in pts if w >= pts[0][0] + self.settle)
                for pts in self.samples.values() if pts[-1][0] - pts[0][0] >= self.min_span]


class ProtocolTab(Tab):
    """A tab without a browser: a real websocket on the live port that reads every window
    the server sends, noting when each arrived (`Tab`, the tests' client), and answers as
    a page does."""

    def vehicle_updates(self, t0: float, t1: float) -> int:
        """How many windows arriving in [t0, t1) moved the main vehicle (a frame in which
        the tab's map shows it somewhere new)."""
        n, arrived = 0, self.arrived[:]
        for _, text in self.windows(bisect.bisect_left(arrived, t0),
                                    bisect.bisect_left(arrived, t1)):
            if b"/run0/vehicle" in text and any(
                    m.get("name") == "/run0/vehicle" and m.get("type") in
                    ("SetPositionMessage", "SetOrientationMessage")
                    for m in msgspec.msgpack.decode(text).get("messages", [])):
                n += 1
        return n

    def answer_ms(self, uuid: str, value, want: str, timeout: float = 5.0) -> float:
        """From sending `value` to the element `uuid` to the first window holding `want`
        (ms; -1 after `timeout` s)."""
        i0, b = len(self.messages), want.encode()
        t0 = time.perf_counter()
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
        while time.perf_counter() - t0 < timeout:
            for t, text in self.windows(i0):
                if b in text:
                    return (t - t0) * 1000.0
            time.sleep(0.005)
        return -1.0


def protocol_tabs(n: int, port: int, vport: int, path: str = "") -> list[ProtocolTab]:
    return [ProtocolTab(vport, f"http://127.0.0.1:{port}", path) for _ in range(n)]


def pointer_figures(ms: list[float]) -> dict:
    """Median and p90 (nearest rank, the lower) of pointer answers, ms; NaN without any."""
    return {"pointer_ms_median": statistics.median(ms) if ms else float("nan"),
            "pointer_ms_p90": sorted(ms)[int(0.9 * (len(ms) - 1))] if ms else float("nan"),
            "pointer_answers": len(ms)}


def protocol_summary(tabs: list[ProtocolTab], t0: float, t1: float,
                     ms: list[float]) -> dict:
    ups = [tab.vehicle_updates(t0, t1) / (t1 - t0) for tab in tabs]
    return {"tabs": len(tabs), "vehicle_updates_median": statistics.median(ups),
            "vehicle_updates_min": min(ups), "vehicle_updates_max": max(ups),
            **pointer_figures(ms)}


def protocol_line(pr: dict) -> str:
    return (f"  and {pr['tabs']} protocol clients (websockets that read everything, draw "
            f"nothing): the vehicle moved in {pr['vehicle_updates_median']:.1f} windows a "
            f"second (median; min {pr['vehicle_updates_min']:.1f})" +
            (f"; pointer answer over the wire median {pr['pointer_ms_median']:.0f} ms, p90 "
             f"{pr['pointer_ms_p90']:.0f} ms over {pr['pointer_answers']}"
             if pr["pointer_answers"] else ""))


FOLLOW = "Follow the presenter's camera"


def n_browsers(args, n: int) -> int:
    return n if args.browser_tabs is None else min(args.browser_tabs, n)


def followers_part(pw, args, port, vport, api) -> dict:
    tabs = Tabs(pw, args.tabs_per_browser)
    ptabs: list[ProtocolTab] = []
    try:
        b0 = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        tabs.browsers.insert(0, b0)
        url = landing_src(b0, port, vport)
        teacher = b0.new_context(viewport=VIEWPORT).new_page()
        teacher.goto(url)
        sid = wait_all("the presenter's session",
                       lambda: [s["id"] for s in api.get("/live/sessions").json()])[0]
        teacher.get_by_role("tab", name="Run").wait_for(timeout=120_000)
        furl = landing_src(b0, port, vport, f"?follow={sid}" +
                           ("&view=full" if args.full_followers else ""))
        view = "light" if "/static/follow.html" in furl else "full"
        nb = n_browsers(args, args.followers)
        pages = [tabs.new(furl) for _ in range(nb)]
        ptabs = protocol_tabs(args.followers - nb, port, vport, f"/follow/{sid}")
        for p in pages:
            p.get_by_role("checkbox", name=FOLLOW).wait_for(timeout=300_000)
        wait_all("the followers", lambda: api.get("/live/stats").json()["views"]
                 >= args.followers + 1)
        switches = [until(lambda t=t: t.uuid("GuiCheckboxMessage",
                                              lambda pr: pr.get("label") == FOLLOW),
                          "a follow switch", 120.0, error=SystemExit) for t in ptabs]
        sampler = Sampler(port)
        teacher.get_by_role("button", name="Play").click()
        time.sleep(3.0)
        st0, t0 = api.get("/live/stats").json(), time.perf_counter()
        draws0 = [light_draws(p) for p in pages]
        fps = fps_all(pages + [teacher], args.seconds)
        draws = [(light_draws(p) - a) / (time.perf_counter() - t0)
                 for p, a in zip(pages, draws0, strict=True)]
        st1, s1, t1 = api.get("/live/stats").json(), api.get("/live/sessions").json(), \
            time.perf_counter()
        speeds = sampler.stop()  # the run's own stretch of play (it stops at its goal)
        sim = min(speeds) if speeds else float("nan")
        ms = []
        for p in pages:
            for _ in range(args.clicks):
                box = p.get_by_role("checkbox", name=FOLLOW).bounding_box()
                want = "whole map" if "presenter's." in p.inner_text("body") else \
                    "Camera: the presenter's."
                p.evaluate(WATCH_ANSWER, want)
                p.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
                p.wait_for_function("() => window.__answer !== null", timeout=10_000)
                v = p.evaluate("() => window.__answer")
                if v >= 0:
                    ms.append(v)
        pms = []
        for t, uuid in zip(ptabs, switches, strict=True):
            for k in range(args.clicks):  # off, on, ... (it starts on)
                on = k % 2 == 1
                v = t.answer_ms(uuid, on, "Camera: the presenter's." if on else
                                "Camera: the whole map")
                if v >= 0:
                    pms.append(v)
        f = fps[:-1] or [float("nan")]
        out = {"tabs": len(pages), "view": view, "fps_median": statistics.median(f),
               "fps_min": min(f),
               "fps_max": max(f), "presenter_fps": fps[-1], **pointer_figures(ms),
               "sessions": len(s1), "sim_speed": sim,
               "server_ticks_per_s": (st1["ticks"] - st0["ticks"]) / (t1 - t0),
               "render_tick_cpu_ms": st1["render_tick_cpu_ms"],
               "server_cores": (st1["cpu_s"] - st0["cpu_s"]) / (t1 - t0)}
        if view == "light" and draws:  # how often each light page redrew its map
            out["map_updates_median"] = statistics.median(draws)
            out["map_updates_min"] = min(draws)
        if ptabs:
            out["protocol"] = protocol_summary(ptabs, t0, t1, pms)
        return out
    finally:
        for t in ptabs:
            t.close()
        tabs.close()


def students_part(pw, args, port, vport, api) -> dict:
    tabs = Tabs(pw, args.tabs_per_browser)
    ptabs: list[ProtocolTab] = []
    try:
        base_rss = api.get("/live/stats").json()["rss_mb"]
        b0 = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        url = landing_src(b0, port, vport)
        b0.close()
        nb = n_browsers(args, args.students)
        pages = [tabs.new(url) for _ in range(nb)]
        ptabs = protocol_tabs(args.students - nb, port, vport)
        for p in pages:
            p.get_by_role("button", name="Play").wait_for(timeout=300_000)
        plays = [until(lambda t=t: t.uuid("GuiButtonGroupMessage",
                                          lambda pr: "Play" in pr.get("options", ())),
                       "a Play button", 120.0, error=SystemExit) for t in ptabs]
        sids = [until(lambda t=t: next((m.group(1).decode() for x in t.texts()
                                        if (m := re.search(rb"session `?([0-9a-f]{8})", x))),
                                       None), "a session's id", 120.0, error=SystemExit)
                for t in ptabs]
        wait_all("the sessions", lambda: len(api.get("/live/sessions").json())
                 >= args.students)
        time.sleep(2.0)
        rss_open = api.get("/live/stats").json()["rss_mb"]
        sampler = Sampler(port)
        for t, uuid in zip(ptabs, plays, strict=True):
            t.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": "Play"}})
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
            for t, uuid, sid in zip(ptabs, plays, sids, strict=True):
                if sid in idle:
                    t.send({"type": "GuiUpdateMessage", "uuid": uuid,
                            "updates": {"value": "Play"}})
            time.sleep(2.0)
        time.sleep(3.0)
        st0, t0 = api.get("/live/stats").json(), time.perf_counter()
        fps = fps_all(pages, args.seconds) or [float("nan")]
        st, t1 = api.get("/live/stats").json(), time.perf_counter()
        speeds = sampler.stop()
        s1 = api.get("/live/sessions").json()
        out = {"tabs": len(pages), "fps_median": statistics.median(fps), "fps_min": min(fps),
               "fps_max": max(fps), "realtime_min": min(speeds) if speeds else float("nan"),
               "realtime_median": statistics.median(speeds) if speeds else float("nan"),
               "playing": len(speeds), "sessions": len(s1),
               "realtime_window_s": sampler.min_span,
               "behind_max_s": max(sampler.behind(), default=float("nan")),
               "rss_mb_before": base_rss, "rss_mb_open": rss_open,
               "rss_mb_playing": st["rss_mb"],
               "mb_per_session": (rss_open - base_rss) / max(len(s1), 1),
               "mb_per_session_playing": (st["rss_mb"] - base_rss) / max(len(s1), 1),
               "render_tick_cpu_ms": st["render_tick_cpu_ms"],
               "render_tick_ms": st["render_tick_ms"],
               "server_ticks_per_s": (st["ticks"] - st0["ticks"]) / (t1 - t0),
               "server_cores": (st["cpu_s"] - st0["cpu_s"]) / (t1 - t0)}
        if ptabs:
            out["protocol"] = protocol_summary(ptabs, t0, t1, [])
        return out
    finally:
        for t in ptabs:
            t.close()
        tabs.close()


def count(text: str) -> int:
    """A whole number >= 0 (argparse: a message and exit code 2 otherwise)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"{n} is below 0")
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--followers", type=int, default=30)
    ap.add_argument("--students", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--clicks", type=int, default=2, help="pointer answers per follower")
    ap.add_argument("--tabs-per-browser", type=int, default=10)
    ap.add_argument("--part", choices=("followers", "students", "both"), default="both")
    ap.add_argument("--full-followers", action="store_true",
                    help="the followers open the full (WebGL) follow view, not the light "
                    "one a follow link gives a browser without a GPU")
    ap.add_argument("--browser-tabs", type=count, default=None,
                    help="only this many tabs of each part are browsers, the rest protocol "
                    "clients (default: all browsers)")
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
                print(f"followers: {f['tabs']} tabs ({f['view']} view) on one session "
                      f"playing at 1x: page "
                      f"frames/s median {f['fps_median']:.1f}, min {f['fps_min']:.1f} "
                      f"(target >= 15), presenter {f['presenter_fps']:.1f}; pointer "
                      f"median {f['pointer_ms_median']:.0f} ms, p90 "
                      f"{f['pointer_ms_p90']:.0f} ms over {f['pointer_answers']} answers "
                      f"(target < 150); {f['sessions']} session(s), the run at "
                      f"{f['sim_speed']:.2f}x; server {f['server_ticks_per_s']:.0f} "
                      f"render ticks/s, {f['render_tick_cpu_ms']:.2f} ms CPU a tick, "
                      f"{f['server_cores']:.2f} cores; load {loads[-1]:.1f}", flush=True)
                if "map_updates_median" in f:
                    print(f"  the light pages redrew their maps {f['map_updates_median']:.1f} "
                          f"times a second (median; min {f['map_updates_min']:.1f}): each "
                          "paces itself to what its device keeps up with", flush=True)
                if "protocol" in f:
                    print(protocol_line(f["protocol"]), flush=True)
            if args.part in ("students", "both"):
                out["students"] = students_part(pw, args, port, vport, api)
                loads.append(os.getloadavg()[0])
                s = out["students"]
                print(f"students: {s['tabs']} sessions each playing at 1x: page frames/s "
                      f"median {s['fps_median']:.1f}, min {s['fps_min']:.1f} (target >= 5); "
                      f"simulated s per wall s min {s['realtime_min']:.2f}, median "
                      f"{s['realtime_median']:.2f} over the {s['playing']} runs that played >= "
                      f"{s['realtime_window_s']:.0f} s (target "
                      f">= 1x), each at most {s['behind_max_s']:.2f} s behind real time "
                      f"after its first {Sampler.settle:.0f} s; server RSS "
                      f"{s['rss_mb_before']:.0f} MB before, "
                      f"{s['rss_mb_open']:.0f} MB with {s['sessions']} sessions open = "
                      f"{s['mb_per_session']:.1f} MB a session "
                      f"({s['mb_per_session_playing']:.1f} MB playing); the server "
                      f"used {s['server_cores']:.2f} cores; load "
                      f"{loads[-1]:.1f}", flush=True)
                if "protocol" in s:
                    print(protocol_line(s["protocol"]), flush=True)
    finally:
        srv.stop()
    out["load_average"] = max(loads)
    out["load_averages"] = loads
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
