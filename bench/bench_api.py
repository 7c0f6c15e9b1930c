"""REST API benchmark: worker scaling, polling throughput, memory.

    python bench/bench_api.py [--scenario narrow-waterway] [--big-runs 100]

Prints (1) the wall time of a job of 8 runs with 1 and with 2 local workers and their
ratio (target >= 1.7x), (2) requests per second for GET /api/jobs/{id} while a job
runs, (3) the server's peak RSS, all its processes together, during a 100-run job
(target < 1.5 GB). Each server is `auv-sandbox api` on 127.0.0.1 with a fresh data
folder, stopped at the end (also on error or Ctrl-C).
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import psutil

TERMINAL = ("succeeded", "failed", "cancelled")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, workers: int, data_dir: Path):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "AUV_DATA_DIR": str(data_dir), "AUV_WORKERS": str(workers)}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "planner", "api", "--port", str(self.port),
             "--log-level", "warning"], env=env, start_new_session=True,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/api/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.stop()
        raise SystemExit("the server did not start")

    def rss(self) -> int:
        try:
            p = psutil.Process(self.proc.pid)
            procs = [p, *p.children(recursive=True)]
        except psutil.NoSuchProcess:
            return 0
        total = 0
        for q in procs:
            try:
                total += q.memory_info().rss
            except psutil.NoSuchProcess:
                pass
        return total

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def submit(url: str, body: dict) -> str:
    r = httpx.post(url + "/api/jobs", json=body, timeout=30)
    r.raise_for_status()
    return r.json()["id"]


def wait(url: str, job_id: str, timeout: float = 3600) -> dict:
    deadline = time.monotonic() + timeout
    with httpx.Client(timeout=30) as http:  # one connection: polling must not load the CPU
        while time.monotonic() < deadline:
            job = http.get(f"{url}/api/jobs/{job_id}").json()
            if job["status"] in TERMINAL:
                return job
            time.sleep(0.1)
    raise SystemExit(f"job {job_id} did not finish")


def timed_job(url: str, body: dict) -> float:
    t0 = time.perf_counter()
    job = wait(url, submit(url, body))
    assert job["status"] == "succeeded", job
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="narrow-waterway", help="bundled scenario")
    ap.add_argument("--big-runs", type=int, default=100, help="runs of the memory job")
    ap.add_argument("--poll-seconds", type=float, default=3.0)
    args = ap.parse_args()
    eight = {"scenario": args.scenario, "seeds": list(range(8))}
    warm = {"scenario": args.scenario, "seeds": [100, 101]}  # spawns and warms the pool
    times = {}
    with tempfile.TemporaryDirectory(prefix="auv-bench-") as tmp:
        for workers in (1, 2):
            srv = Server(workers, Path(tmp) / f"w{workers}")
            try:
                timed_job(srv.url, warm)
                times[workers] = timed_job(srv.url, eight)
                print(f"8 runs of {args.scenario}, {workers} worker(s): "
                      f"{times[workers]:.2f} s", flush=True)
                if workers != 2:
                    continue
                job_id = submit(srv.url, eight)
                n, t0 = 0, time.perf_counter()
                with httpx.Client(base_url=srv.url, timeout=10) as http:
                    while time.perf_counter() - t0 < args.poll_seconds:
                        assert http.get(f"/api/jobs/{job_id}").status_code == 200
                        n += 1
                dt = time.perf_counter() - t0
                status = http_status(srv.url, job_id)
                print(f"GET /api/jobs/{{id}} while a job runs: {n / dt:.0f} requests/s "
                      f"({n} in {dt:.1f} s, one client; job {status} at the end)", flush=True)
                wait(srv.url, job_id)

                peak, stop = [srv.rss()], threading.Event()

                def sample(srv=srv, peak=peak, stop=stop) -> None:
                    while not stop.is_set():
                        peak.append(srv.rss())
                        time.sleep(0.5)

                th = threading.Thread(target=sample, daemon=True)
                th.start()
                t0 = time.perf_counter()
                big = wait(srv.url, submit(srv.url, {"scenario": args.scenario,
                                                     "seeds": list(range(args.big_runs))}))
                stop.set()
                th.join()
                print(f"{args.big_runs}-run job: {big['status']} in "
                      f"{time.perf_counter() - t0:.1f} s; peak RSS of the server and its "
                      f"workers {max(peak) / 2**20:.0f} MiB (target < 1536 MiB)", flush=True)
            finally:
                srv.stop()
    ratio = times[1] / times[2]
    print(f"speed-up 2 vs 1 workers: {ratio:.2f}x (target >= 1.7x)")


def http_status(url: str, job_id: str) -> str:
    return httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json()["status"]


if __name__ == "__main__":
    main()
