"""Benchmark of the live view while a scenario (`moving-obstacles` by default) plays with
the barrier field layer on, as a person sees it in headless Chromium:

- page frames/s: `requestAnimationFrame` callbacks counted inside the page (target >= 20),
  with the Run tab (plot and readouts) open and with the World tab open;
- pointer latency: from a `pointerdown` on the map (Select tool: an obstacle, then open
  water, alternately) to the page showing the server's answer (the selection text);
  target < 150 ms;
- frames sent by the server per second and the wall and CPU time of one tick of its
  render loop, the simulated seconds per wall second the run kept, the latency of
  GET /api/scenarios meanwhile, and (with --sessions N > 1) the server's memory with N
  live sessions open;
- where the page's time goes (Chrome's own counters, CDP `Performance.getMetrics`): the
  share of the page's main thread that was busy, and that spent in JavaScript; what the
  canvas draws (draw calls, triangles, line segments); with --layers, the time of one
  redraw with each kind of drawable (ground image, lines, meshes, labels) hidden in turn.

    python bench/bench_live.py [--seconds 10] [--clicks 12] [--sessions 10] [--fps F]
        [--scenario NAME|FILE] [--speed 1x] [--page landing|full] [--layers]
        [--switches N]

With --switches N, it also chooses the View tab's Field layer N times while playing and
N times paused, and times each from the pointer's press on the option to the map showing
the new layer (half the map's pixels changed, sampled from the canvas); target <= 200 ms
(issue 18: 575-1017 ms on archipelago-500m).

A scenario without a static polygon or circle to click (a raster coast) is measured
without pointer answers. A world over the REST API's default grid limit is served with
AUV_MAX_GRID_CELLS raised to fit it.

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
from tests.server.live.browser.conftest import ARGS, CHROMIUM, VIEWPORT, free_port  # noqa: E402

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


# what the page's WebGL canvas draws each redraw: draw calls, triangles and the line
# segments (each an instance of a LineSegments2, which software WebGL pays for one by one)
SCENE = """() => { const m = window.__viserMutable; let segs = 0, lines = 0;
  m.scene.traverse(o => { if (o.isLineSegments2 && o.visible) { lines++;
    const a = o.geometry.attributes.instanceStart; segs += a ? a.count : 0; } });
  const i = window.__viserTestpoints.rendererInfo.render;
  return {draw_calls: i.calls, triangles: i.triangles, line_nodes: lines, line_segments: segs};
}"""

# --layers: redraw continuously while paused (viser redraws on demand) ...
FORCE_REDRAW = """() => { if (window.__force) return; window.__force = true;
  const f = () => { window.__viserMutable.requestRender(); requestAnimationFrame(f); };
  requestAnimationFrame(f); }"""
# ... with one kind of drawable hidden (viser resets a node's own visibility every frame,
# so the three.js objects under it are hidden); returns how many were hidden
HIDE = """(kind) => { const m = window.__viserMutable; window.__hidden = [];
  const named = new Set(Object.values(m.nodeRefFromName).filter(o => o));
  const under = (o) => { for (let a = o.parent; a; a = a.parent) if (named.has(a)) return true;
                         return false; };
  const pick = {
    ground: (o) => o.isMesh && !o.isLineSegments2 && o.material && o.material.map && under(o),
    lines: (o) => o.isLineSegments2,
    meshes: (o) => o.isMesh && !o.isLineSegments2 && !(o.material && o.material.map) && under(o),
    labels: (o) => o.isMesh && !under(o) && !(o.material && o.material.uniforms
                                             && o.material.uniforms.depthMap),
    all: (o) => o.isMesh || o.isLine || o.isPoints }[kind];
  m.scene.traverse(o => { if (o.visible && pick(o)) {
    o.visible = false; window.__hidden.push(o); } });
  return window.__hidden.length; }"""
UNHIDE = """() => { for (const o of window.__hidden || []) o.visible = true;
  window.__hidden = []; }"""
LAYER_KINDS = {"ground": "the ground image", "lines": "every line-segments node",
               "meshes": "obstacles, markers and vehicles (meshes)",
               "labels": "the labels (obstacle numbers)", "all": "everything"}


# --switches: from the pointerdown on a Field layer option to the first animation frame
# whose map (a 48 x 48 sample of the WebGL canvas over the map's rectangle) differs from
# the one before the click in at least half its pixels; window.__switch (-1 after 10 s)
WATCH_SWITCH = """([x0, y0, x1, y1]) => { window.__switch = null;
  const gl = [...document.querySelectorAll('canvas')].find(c => c.dataset.engine);
  const r = gl.getBoundingClientRect(), k = gl.width / r.width, n = 48;
  const c = document.createElement('canvas'); c.width = n; c.height = n;
  const cx = c.getContext('2d', {willReadFrequently: true});
  const sample = () => { cx.drawImage(gl, (x0 - r.x) * k, (y0 - r.y) * k, (x1 - x0) * k,
                                      (y1 - y0) * k, 0, 0, n, n);
                         return cx.getImageData(0, 0, n, n).data; };
  const base = sample(); let t0 = null, frames = 0;
  document.addEventListener('pointerdown', () => { t0 = performance.now(); },
                            {capture: true, once: true});
  const deadline = performance.now() + 10000;
  const poll = () => {
    if (t0 !== null) { const s = sample(); let changed = 0; frames++;
      for (let i = 0; i < s.length; i += 4)
        if (Math.abs(s[i] - base[i]) + Math.abs(s[i + 1] - base[i + 1])
            + Math.abs(s[i + 2] - base[i + 2]) > 40) changed++;
      if (changed >= n * n / 2) { window.__switch = [performance.now() - t0, frames];
                                  return; } }
    if (performance.now() > deadline) { window.__switch = [-1, frames]; return; }
    requestAnimationFrame(poll); };
  requestAnimationFrame(poll); }"""
SWITCH_KINDS = ("arrival time t_c", "barrier h", "none", "barrier h")


def field_switches(page, n: int, W: float, H: float) -> list[tuple[float, int]]:
    """(milliseconds, page frames) from choosing a Field layer (View tab) to the map
    showing it, for `n` choices in turn (t_c, h, none, h, ...); a switch not shown within
    10 s is left out."""
    page.get_by_role("tab", name="View").click()
    (x0, y1), (x1, y0) = to_px(page, 0.0, 0.0, W, H), to_px(page, W, H, W, H)
    out = []
    for k in range(n):
        page.get_by_role("combobox", name="Field layer").click()
        page.wait_for_timeout(300)
        page.evaluate(WATCH_SWITCH, [x0, y0, x1, y1])
        page.get_by_role("option", name=SWITCH_KINDS[k % len(SWITCH_KINDS)],
                         exact=True).click()
        page.wait_for_function("() => window.__switch !== null", timeout=15_000)
        ms, frames = page.evaluate("() => window.__switch")
        if ms >= 0:
            out.append((ms, frames))
        page.wait_for_timeout(1500)
    return out


def layer_costs(page, reps: int = 3, seconds: float = 2.5) -> dict[str, dict[str, float]]:
    """Milliseconds per redraw of the whole scene and with each kind of drawable hidden,
    measured in turn (`reps` rounds, median), the page redrawing continuously."""
    page.evaluate(FORCE_REDRAW)
    ms: dict[str, list[float]] = {}
    hidden: dict[str, int] = {}
    for _ in range(reps):
        for kind in ("none", *LAYER_KINDS):
            hidden[kind] = page.evaluate(HIDE, kind) if kind != "none" else 0
            page.wait_for_timeout(300)
            ms.setdefault(kind, []).append(1000.0 / page_fps(page, seconds))
            page.evaluate(UNHIDE)
    return {k: {"ms_per_redraw": statistics.median(v), "objects_hidden": hidden[k]}
            for k, v in ms.items()}


def page_metrics(cdp) -> dict[str, float]:
    return {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}


def page_fps(page, seconds: float, cdp=None, out=None, tag: str = "") -> float:
    """requestAnimationFrame callbacks a second; with `cdp`, also the share of the
    page's main thread busy (TaskDuration) and in JavaScript (ScriptDuration) into
    out[f"page_busy_{tag}"], out[f"page_script_{tag}"]."""
    page.evaluate(COUNT_FRAMES)
    m0 = page_metrics(cdp) if cdp is not None else None
    t0 = time.perf_counter()
    page.wait_for_timeout(seconds * 1000)
    n = page.evaluate("() => window.__frames")
    dt = time.perf_counter() - t0
    if cdp is not None:
        m1 = page_metrics(cdp)
        out[f"page_busy_{tag}"] = (m1["TaskDuration"] - m0["TaskDuration"]) / dt
        out[f"page_script_{tag}"] = (m1["ScriptDuration"] - m0["ScriptDuration"]) / dt
    return n / dt


def to_px(page, x: float, y: float, W: float, H: float):
    box = page.locator("canvas").first.bounding_box()
    k = box["height"] / (max(H, W / 1.25) * 1.06)
    return (box["x"] + box["width"] / 2 + (x - W / 2) * k,
            box["y"] + box["height"] / 2 - (y - H / 2) * k)


def click_targets(sc) -> list[tuple[tuple[float, float], str]] | None:
    """An obstacle to select (the largest static polygon or circle, at an inner point) and
    open water (the sampled point furthest from every obstacle), clicked in turn; None
    when the world has nothing the Select tool picks."""
    from shapely.geometry import Point
    from shapely.ops import unary_union

    from planner.world.geometry import obstacle_geometry

    shapes = [(i, obstacle_geometry(o)) for i, o in enumerate(sc.obstacles)
              if o.kind != "raster" and not getattr(o, "moving", False)]
    if not shapes:
        return None
    i, g = max(shapes, key=lambda ig: ig[1].area)
    p = g.representative_point()
    every = unary_union([obstacle_geometry(o) for o in sc.obstacles])
    W, H = sc.map.width, sc.map.height
    water = max(((W * a / 10, H * b / 10) for a in range(1, 10) for b in range(1, 10)),
                key=lambda q: every.distance(Point(q)))
    return [((p.x, p.y), f"obstacles[{i}]"), (water, "Nothing selected")]


def pointer_latencies(page, clicks: int, sc) -> list[float]:
    targets = click_targets(sc)
    out: list[float] = []
    for k in range(clicks if targets else 0):
        (x, y), want = targets[k % 2]
        page.evaluate(WATCH_ANSWER, want)
        page.mouse.click(*to_px(page, x, y, sc.map.width, sc.map.height))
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
    ap.add_argument("--scenario", default="moving-obstacles",
                    help="bundled name or scenario file played (default moving-obstacles)")
    ap.add_argument("--speed", default="1x (real time)",
                    help="the Run tab's Speed choice while playing (default 1x)")
    ap.add_argument("--page", choices=("landing", "full"), default="landing",
                    help="landing: the live view as the landing page opens it for this "
                    "browser (software WebGL: half resolution); full: viser's page at "
                    "full resolution")
    ap.add_argument("--layers", action="store_true",
                    help="after the run, paused, redraw continuously and time a redraw "
                    "with each kind of drawable hidden in turn (ground image, lines, "
                    "meshes, labels)")
    ap.add_argument("--switches", type=int, default=0,
                    help="choose the Field layer this many times (t_c, h, none, h, ...) "
                    "while playing and as many paused, timing each until the map shows it")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    from planner.contract.scenario import load_scenario

    sc = load_scenario(args.scenario)
    nodes = sc.map.shape[0] * sc.map.shape[1]

    port, vport = free_port(), free_port()
    data = tempfile.mkdtemp(prefix="auv-bench-")
    env = {**os.environ, "AUV_DATA_DIR": data, "AUV_WORKERS": "1"}
    if nodes > int(env.get("AUV_MAX_GRID_CELLS", "250000")):
        env["AUV_MAX_GRID_CELLS"] = str(nodes)
    proc = subprocess.Popen([sys.executable, "-m", "planner", "serve", "--scenario",
                             args.scenario, "--port", str(port), "--viser-port",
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
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)  # a loaded machine
    out: dict[str, object] = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            base_rss = api.get("/live/stats").json()["rss_mb"]
            ctx = browser.new_context(viewport=VIEWPORT)
            page = ctx.new_page()
            cdp = ctx.new_cdp_session(page)
            cdp.send("Performance.enable")
            url = viser_url
            if args.page == "landing":  # the address the landing page's frame opens
                probe = browser.new_context(viewport=VIEWPORT)
                probe.route(f"http://127.0.0.1:{vp}/**", lambda route: route.abort())
                lp = probe.new_page()  # its frame is not loaded: no session of its own
                lp.goto(f"http://127.0.0.1:{port}/")
                lp.wait_for_function("() => document.getElementById('live').src")
                url = lp.get_attribute("#live", "src")
                probe.close()
            out["url"] = url
            page.goto(url)
            page.wait_for_selector("canvas", timeout=30_000)
            while api.get("/live/stats").json()["sessions"] < 1:
                time.sleep(0.2)
            # the panel (a large world's first fields take a while), then the first render
            page.get_by_role("tab", name="Run").wait_for(timeout=180_000)
            page.wait_for_timeout(3000)
            out["page_fps_paused"] = page_fps(page, 3.0, cdp, out, "paused")
            page.get_by_role("tab", name="Run").click()  # field layer: barrier h (default)
            page.get_by_role("combobox", name="Speed").click()
            page.get_by_role("option", name=args.speed, exact=True).click()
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
            sim0 = api.get("/live/sessions").json()[0]["t"]
            st = api.get("/live/stats").json()
            f0, k0, t0 = st["frames_sent"], st["ticks"], time.perf_counter()
            th.start()
            out["page_fps_playing_run_tab"] = page_fps(page, args.seconds, cdp, out,
                                                       "playing")
            out["scene"] = page.evaluate(SCENE)
            st = api.get("/live/stats").json()
            f1, t1 = st["frames_sent"], time.perf_counter()
            sim1 = api.get("/live/sessions").json()[0]["t"]
            stop.set()
            th.join()
            out["fps"] = (f1 - f0) / (t1 - t0)
            out["ticks_per_s"] = (st["ticks"] - k0) / (t1 - t0)
            out["render_tick_ms"] = st["render_tick_ms"]
            out["render_tick_p95_ms"] = st["render_tick_p95_ms"]
            out["render_tick_max_ms"] = st["render_tick_max_ms"]
            out["render_tick_cpu_ms"] = st["render_tick_cpu_ms"]
            out["sim_speed"] = (sim1 - sim0) / (t1 - t0)
            lat.sort()
            out["api_latency_ms_median"] = statistics.median(lat)
            out["api_latency_ms_p95"] = lat[int(0.95 * (len(lat) - 1))]
            page.get_by_role("tab", name="World").click()
            out["page_fps_playing_world_tab"] = page_fps(page, args.seconds / 2)
            ms = sorted(pointer_latencies(page, args.clicks, sc))
            out["pointer_answers"] = len(ms)
            out["pointer_ms_median"] = statistics.median(ms) if ms else float("nan")
            out["pointer_ms_p90"] = ms[int(0.9 * (len(ms) - 1))] if ms else float("nan")
            out["still_playing"] = api.get("/live/stats").json()["sessions"] == 1 and \
                bool(api.get("/live/sessions").json()[0]["playing"])
            W, H = sc.map.width, sc.map.height
            if args.switches:
                out["switch_ms_playing"] = field_switches(page, args.switches, W, H)
            page.get_by_role("tab", name="Run").click()
            page.get_by_role("button", name="Pause").click()
            if args.switches:
                page.wait_for_timeout(1500)
                out["switch_ms_paused"] = field_switches(page, args.switches, W, H)
            if args.layers:
                out["layers"] = layer_costs(page)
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
    out["load_average"] = os.getloadavg()[0]
    print(f"live view opened at {out['url']}")
    print(f"page frames/s (requestAnimationFrame), {sc.name} playing at {args.speed} with "
          f"the field layer h: {out['page_fps_playing_run_tab']:.1f} with the Run tab open, "
          f"{out['page_fps_playing_world_tab']:.1f} with the World tab open, "
          f"{out['page_fps_paused']:.1f} paused (target >= 20); the page's main thread "
          f"busy {100 * out['page_busy_playing']:.0f} % while playing "
          f"({100 * out['page_script_playing']:.0f} % in JavaScript), "
          f"{100 * out['page_busy_paused']:.0f} % paused")
    sc_ = out["scene"]
    print(f"the canvas while playing: {sc_['draw_calls']} draw calls, {sc_['triangles']} "
          f"triangles, {sc_['line_segments']} line segments in {sc_['line_nodes']} nodes")
    if "layers" in out:
        base = out["layers"]["none"]["ms_per_redraw"]
        print(f"a redraw, paused, redrawing continuously: {base:.0f} ms")
        for kind, what in LAYER_KINDS.items():
            r = out["layers"][kind]
            print(f"  without {what} ({r['objects_hidden']} objects): "
                  f"{r['ms_per_redraw']:.0f} ms ({r['ms_per_redraw'] - base:+.0f})")
    if out["pointer_answers"]:
        print(f"pointer answers while playing: median {out['pointer_ms_median']:.0f} ms, "
              f"p90 {out['pointer_ms_p90']:.0f} ms over {out['pointer_answers']} of "
              f"{args.clicks} clicks (target < 150)")
    else:
        print("pointer answers: not measured (nothing in this world for Select to pick)")
    print(f"frames sent by the server per second: {out['fps']:.1f} of "
          f"{out['ticks_per_s']:.1f} render ticks/s (a tick: median "
          f"{out['render_tick_ms']:.1f} ms wall, {out['render_tick_cpu_ms']:.1f} ms CPU; "
          f"p95 {out['render_tick_p95_ms']:.1f} ms, max {out['render_tick_max_ms']:.0f} ms); "
          f"the run kept {out['sim_speed']:.2f} simulated s per wall s; GET /api/scenarios "
          f"meanwhile: median {out['api_latency_ms_median']:.1f} ms, "
          f"p95 {out['api_latency_ms_p95']:.1f} ms; load average "
          f"{out['load_average']:.1f}")
    for when in ("playing", "paused"):
        sw = out.get(f"switch_ms_{when}")
        if sw is not None:
            ms = [m for m, _ in sw]
            print(f"field layer switches {when}: " + (
                f"median {statistics.median(ms):.0f} ms, max {max(ms):.0f} ms over "
                f"{len(ms)} of {args.switches} (target <= 200); each (ms/page frames): "
                + ", ".join(f"{m:.0f}/{f}" for m, f in sw) if sw else
                "none shown within 10 s"))
    if "sessions" in out:
        print(f"server RSS: {out['rss_mb_no_session']:.0f} MB idle, "
              f"{out['rss_mb_with_sessions']:.0f} MB with {out['sessions']} sessions = "
              f"{out['mb_per_session']:.1f} MB a session (target < 100)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
