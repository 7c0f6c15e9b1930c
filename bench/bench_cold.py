"""Cold start of `auv-sandbox serve`, as the README's first command meets it on a fresh
machine: how long until its URL answers, until a first `POST /api/plan` of `convergence`
returns, until a first Play moves the vehicle in a real (headless Chromium) tab, and until
the compiled kernels are ready; and whether any child process of the server is left as a
zombie (`<defunct>`) once the background compile has ended.

    python bench/bench_cold.py [--cache empty|warm] [--no-browser]

`--cache empty` (the default) points NUMBA_CACHE_DIR at a new empty folder (every kernel
compiles, as on a fresh machine); `warm` uses a folder a first run has filled. Prints the
figures and, last, one JSON line with the load average. Targets (issue 18): the URL within
10 s, a first plan or Play within 5 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.helpers.wait import until  # noqa: E402
from tests.server.live.browser.conftest import ARGS, CHROMIUM, VIEWPORT, free_port  # noqa: E402

CONVERGENCE = json.loads((ROOT / "scenarios" / "convergence.json").read_text())


def zombies(pid: int) -> list[str]:
    out = subprocess.run(["ps", "-o", "pid=,stat=,comm=", "--ppid", str(pid)],
                         capture_output=True, text=True).stdout
    return [line.strip() for line in out.splitlines() if line.split()[1].startswith("Z")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", choices=("empty", "warm"), default="empty")
    ap.add_argument("--cache-dir", help="the NUMBA_CACHE_DIR of --cache warm (default: a "
                    "folder under the system's temp folder, filled by an empty run)")
    ap.add_argument("--no-browser", action="store_true", help="skip the Play measurement")
    args = ap.parse_args()
    cache = (tempfile.mkdtemp(prefix="auv-numba-") if args.cache == "empty" else
             args.cache_dir or os.path.join(tempfile.gettempdir(), "auv-numba-warm"))
    os.makedirs(cache, exist_ok=True)
    port, vport = free_port(), free_port()
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "AUV_WORKERS": "1",
           "AUV_DATA_DIR": tempfile.mkdtemp(prefix="auv-bench-")}
    out: dict = {"cache": args.cache}
    t0 = time.monotonic()
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "auv-sandbox"), "serve",
                             "--scenario", "moving-obstacles", "--port", str(port),
                             "--viser-port", str(vport)], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120.0)

    def answers():
        try:
            return api.get("/", timeout=2.0).status_code == 200
        except httpx.HTTPError:
            return False
    try:
        until(answers, "the URL", 120.0, error=SystemExit)
        out["url_s"] = round(time.monotonic() - t0, 2)
        t1 = time.monotonic()
        r = api.post("/api/plan", json=CONVERGENCE)
        out["plan_s"] = round(time.monotonic() - t1, 2)
        out["plan_status"] = r.status_code
        out["plan_kernels"] = api.get("/live/kernels").json()["pending"]
        if not args.no_browser:
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p:
                b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
                page = b.new_page(viewport=VIEWPORT)
                page.goto(f"http://127.0.0.1:{port}/")
                frame = page.frame_locator("#live")
                frame.get_by_role("button", name="Play").wait_for(timeout=60_000)
                sid = until(lambda: [s["id"] for s in api.get("/live/sessions").json()],
                            "a session", 60.0, error=SystemExit)[0]
                t2 = time.monotonic()
                frame.get_by_role("button", name="Play").click()
                until(lambda: api.get(f"/live/sessions/{sid}/state").json()["readouts"]
                      ["k"] > 0, "the first step", 60.0, error=SystemExit)
                out["play_s"] = round(time.monotonic() - t2, 2)
                t3 = time.monotonic()
                until(lambda: api.get(f"/live/sessions/{sid}/state").json()["readouts"]
                      ["t"] >= 10.0, "10 s of simulated time", 300.0, error=SystemExit)
                out["first_10_sim_s_wall_s"] = round(time.monotonic() - t3, 2)
                b.close()
        st = until(lambda: (s := api.get("/live/kernels").json())["ready"] and s,
                   "the kernels", 900.0, error=SystemExit)
        out["kernels_ready_s"] = round(time.monotonic() - t0, 1)
        out["kernel_groups_s"] = st["loaded"]
        time.sleep(1.0)
        out["zombies"] = zombies(proc.pid)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    for k, v in out.items():
        print(f"{k}: {v}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
