"""REST API benchmark: worker scaling, polling throughput, memory, and hardening.

    python bench/bench_api.py [--scenario narrow-waterway] [--big-runs 100]
                              [--only scaling|hardening]

Scaling prints (1) the wall time of a job of 8 runs with 1 and with 2 local workers and
their ratio (target >= 1.7x), (2) requests per second for GET /api/jobs/{id} while a job
runs, (3) the server's peak RSS, all its processes together, during a 100-run job
(target < 1.5 GB).

Hardening prints (4) /api/health latency (p50, p95, max; target p95 < 100 ms) while ten
POST /api/fields on a 249,001-node grid and a job run at once, with how the ten were
answered (200, or 503 beyond AUV_FIELDS_CONCURRENCY) and the server's RSS before and
after; (5) for a job of 1,000 runs of one ~90 kB scenario: the submission time, the
store's growth on disk, the server's peak RSS while it is stored, and the time to cancel
it; and the answer to the same job with a 1.9 MB scenario (over AUV_MAX_JOB_BYTES).
Then the rows of issue 20 (bench/api_round3.py), each with /api/health p50/p95/max while
it ran: [1] 180,000 unknown keys posted to each body route (status, size, time, RSS);
[9] sweeps of 1,000 and 5,000 metadata keys; [5] POST and DELETE while another program
holds the store's write lock; [4] the long job (convergence, A* at u_max 0.01 and
dt 0.01, 3,600 s; --long-seeds runs) and its store growth, and the same with 1,000
seeds (413); [3] reading its run 0 alone, 8 at once and page by page; [2] the first
coast import of a fresh server (server RSS before and after, with and without its
workers), after 20 s of the fresh server idle, printed too (a fresh server loads its
compiled kernels in a thread meanwhile: that is not the import's doing).

Each server is `auv-sandbox api` on 127.0.0.1 with a fresh data folder, stopped at the
end (also on error or Ctrl-C).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import api_round3  # noqa: E402  (bench/ is on sys.path when run as a script)
import httpx
import psutil

TERMINAL = ("succeeded", "failed", "cancelled")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, workers: int, data_dir: Path, **env_extra: str):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir
        env = {**os.environ, "AUV_DATA_DIR": str(data_dir), "AUV_WORKERS": str(workers),
               **env_extra}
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

    def rss(self, main: bool = False) -> int:
        """RSS of the server and all its processes (`main`: the server's own)."""
        try:
            p = psutil.Process(self.proc.pid)
            procs = [p] if main else [p, *p.children(recursive=True)]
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


def scaling(args: argparse.Namespace) -> None:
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


def percentile(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))]


def padded(name: str, pad_bytes: int) -> dict:
    """A bundled scenario with `pad_bytes` of metadata: a large submission."""
    sc = httpx.get(f"{BUNDLED_URL[0]}/api/scenarios/{name}", timeout=30).json()
    sc["metadata"] = {"notes": "x" * pad_bytes}
    return sc


BUNDLED_URL = [""]


def store_bytes(data_dir: Path) -> int:
    return int(api_round3.store_mib(data_dir, checkpoint=True) * 2**20)


def hardening(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory(prefix="auv-bench-") as tmp:
        srv = Server(1, Path(tmp) / "h", AUV_MAX_RUNS_PER_JOB="1000")
        BUNDLED_URL[0] = srv.url
        try:
            timed_job(srv.url, {"scenario": args.scenario, "seeds": [100]})  # warm the pool
            # (4) health while ten large field requests and a job run
            grid = {"format": 1, "name": "open-498", "map": {"width": 498.0,
                    "height": 498.0, "resolution": 1.0}, "start": {"x": 5.0, "y": 5.0},
                    "goal": {"x": 490.0, "y": 490.0}, "obstacles": [
                        {"kind": "circle", "center": [250.0, 250.0], "radius": 30.0}]}
            idle: list[float] = []
            with httpx.Client(base_url=srv.url, timeout=30) as http:
                for _ in range(60):  # the same requests with nothing else running
                    a = time.perf_counter()
                    http.get("/api/health")
                    idle.append((time.perf_counter() - a) * 1000)
                    time.sleep(0.05)
            job_id = submit(srv.url, {"scenario": args.scenario, "seeds": [0, 1]})
            rss0 = srv.rss()
            codes: list[int] = []

            def field_request() -> None:
                r = httpx.post(srv.url + "/api/fields", json={"scenario": grid},
                               timeout=600)
                codes.append(r.status_code)

            threads = [threading.Thread(target=field_request) for _ in range(10)]
            lat: list[float] = []
            with httpx.Client(base_url=srv.url, timeout=30) as http:
                http.get("/api/health")
                for t in threads:
                    t.start()
                t0 = time.perf_counter()
                while any(t.is_alive() for t in threads) or time.perf_counter() - t0 < 2:
                    a = time.perf_counter()
                    assert http.get("/api/health").status_code == 200
                    lat.append((time.perf_counter() - a) * 1000)
                    time.sleep(0.05)
                    if time.perf_counter() - t0 > 600:
                        break
            for t in threads:
                t.join()
            wait(srv.url, job_id)
            print(f"/api/health while 10 POST /api/fields (249,001 nodes) and a 2-run job "
                  f"run: p50 {percentile(lat, 50):.1f} ms, p95 {percentile(lat, 95):.1f} ms, "
                  f"max {max(lat):.1f} ms over {len(lat)} requests (target p95 < 100 ms; "
                  f"idle before: p50 {percentile(idle, 50):.1f} ms, p95 "
                  f"{percentile(idle, 95):.1f} ms); "
                  f"fields answered {sorted(codes)}; server RSS {rss0 / 2**20:.0f} -> "
                  f"{srv.rss() / 2**20:.0f} MiB", flush=True)

            if args.skip_store:
                return
            # issue 20 (round three), points 1, 3, 4, 5 and 9
            api_round3.many_keys(srv)
            api_round3.wide_sweep(srv)
            api_round3.outside_lock(srv)
            if args.long_seeds:
                api_round3.long_runs(srv, args.long_seeds, wait)
            # (5) a job of 1,000 runs of one scenario
            sc = padded(args.scenario, 90_000)
            body = {"scenario": sc, "seeds": list(range(1000))}
            size = len(json.dumps(body))
            before, peak, stop = store_bytes(srv.data_dir), [srv.rss()], threading.Event()

            def sample() -> None:
                while not stop.is_set():
                    peak.append(srv.rss())
                    time.sleep(0.05)

            th = threading.Thread(target=sample, daemon=True)
            th.start()
            t0 = time.perf_counter()
            big = submit(srv.url, body)
            t_submit = time.perf_counter() - t0
            time.sleep(1.0)
            stop.set()
            th.join()
            grown = store_bytes(srv.data_dir) - before
            t0 = time.perf_counter()
            httpx.delete(f"{srv.url}/api/jobs/{big}", timeout=120).raise_for_status()
            t_cancel = time.perf_counter() - t0
            print(f"1,000-run job of one {len(json.dumps(sc)) / 1e3:.0f} kB scenario "
                  f"({size / 1e6:.2f} MB body): stored in {t_submit:.2f} s, store grew "
                  f"{grown / 2**20:.1f} MiB, peak RSS {max(peak) / 2**20:.0f} MiB, "
                  f"cancelled in {t_cancel:.2f} s", flush=True)
            sc = padded(args.scenario, 1_900_000)
            t0 = time.perf_counter()
            r = httpx.post(srv.url + "/api/jobs", json={"scenario": sc,
                                                        "seeds": list(range(1000))},
                           timeout=120)
            print(f"the same with a 1.9 MB scenario: {r.status_code} in "
                  f"{time.perf_counter() - t0:.2f} s: {r.json()['detail'][:160]}", flush=True)
        finally:
            srv.stop()
        srv = Server(1, Path(tmp) / "coast")  # point 2 wants a fresh server
        try:
            api_round3.first_coast_import(srv)
        finally:
            srv.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="narrow-waterway", help="bundled scenario")
    ap.add_argument("--big-runs", type=int, default=100, help="runs of the memory job")
    ap.add_argument("--poll-seconds", type=float, default=3.0)
    ap.add_argument("--only", choices=["scaling", "hardening"])
    ap.add_argument("--skip-store", action="store_true", help="hardening: health only")
    ap.add_argument("--long-seeds", type=int, default=1, help="hardening: runs of the long "
                    "job (3,600 s at dt 0.01: ~1-3 min each); 0 skips it")
    ap.add_argument("--nice", type=int, default=10, help="niceness of the benchmark and "
                    "its servers (a shared machine)")
    args = ap.parse_args()
    os.nice(args.nice)
    if args.only != "hardening":
        scaling(args)
    if args.only != "scaling":
        hardening(args)


def http_status(url: str, job_id: str) -> str:
    return httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json()["status"]


if __name__ == "__main__":
    main()
