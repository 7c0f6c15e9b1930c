"""The rows of `bench_api.py --only hardening` for issue 20 (REST and store, round three),
points 1-5 and 9: each prints what it did, /api/health latency while it ran (p50, p95,
max), the server's RSS, the store's growth and the time taken. Run through bench_api.py,
which starts and stops the servers (`Server`) and passes them in.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

LONG = {"planner": "astar", "params": {"u_max": 0.01, "dt": 0.01}}  # the long run


def percentile(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))] if v else float("nan")


class Sampler:
    """`sample()` every `every_s` on a thread while the `with` block runs."""

    every_s = 0.1

    def __init__(self):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while True:
            self.sample()
            if self._stop.wait(self.every_s):
                return

    def sample(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()


class HealthProbe(Sampler):
    """GET /api/health every 50 ms on its own connection while the block runs."""

    every_s = 0.05

    def __init__(self, url: str):
        super().__init__()
        self.ms: list[float] = []
        self.failed = 0
        self.http = httpx.Client(base_url=url, timeout=60)

    def sample(self) -> None:
        a = time.perf_counter()
        try:
            ok = self.http.get("/api/health").status_code == 200
        except httpx.HTTPError:
            ok = False
        self.ms.append((time.perf_counter() - a) * 1000)
        self.failed += not ok

    def __exit__(self, *exc: Any) -> None:
        super().__exit__(*exc)
        self.http.close()

    def __str__(self) -> str:
        bad = f", {self.failed} not 200" if self.failed else ""
        return (f"health p50 {percentile(self.ms, 50):.0f} ms, p95 {percentile(self.ms, 95):.0f}"
                f" ms, max {max(self.ms, default=float('nan')):.0f} ms ({len(self.ms)}{bad})")


class Peak(Sampler):
    """The largest value of `fn()` sampled every 0.1 s while the block runs."""

    def __init__(self, fn: Callable[[], int]):
        super().__init__()
        self.fn, self.values = fn, [fn()]

    def sample(self) -> None:
        self.values.append(self.fn())

    @property
    def max_mib(self) -> float:
        return max(self.values) / 2**20


def store_mib(data_dir: Path, checkpoint: bool = False) -> float:
    """The store's files (`checkpoint`: its log moved into the file first, so a write is
    counted once, not in the log and again in the file)."""
    if checkpoint:
        with sqlite3.connect(data_dir / "jobs.sqlite3", timeout=30) as db:
            db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return sum(p.stat().st_size for p in data_dir.glob("jobs.sqlite3*")) / 2**20


def store_used_mib(data_dir: Path) -> float:
    """The pages the store uses (its size as SQLite sees it, its log included, its free
    pages not): unlike the files, the same whatever a checkpoint managed to move."""
    with sqlite3.connect(data_dir / "jobs.sqlite3", timeout=30) as db:
        pages, free, size = (db.execute(f"PRAGMA {p}").fetchone()[0]
                             for p in ("page_count", "freelist_count", "page_size"))
    return (pages - free) * size / 2**20


def many_keys(srv) -> None:
    """Point 1: 180,000 unknown keys (2 MB) posted to each route that takes a body."""
    body = ("{" + ",".join(f'"k{i}":0' for i in range(180_000)) + "}").encode()
    for path in ("/api/jobs", "/api/plan", "/api/fields", "/api/scenarios/coast"):
        with HealthProbe(srv.url) as probe, Peak(srv.rss) as peak:
            t0 = time.perf_counter()
            r = httpx.post(srv.url + path, content=body, timeout=600,
                           headers={"content-type": "application/json"})
            dt = time.perf_counter() - t0
        print(f"[1] {len(body) / 1e6:.1f} MB of 180,000 unknown keys to {path}: {r.status_code} "
              f"of {len(r.content):,} bytes in {dt:.2f} s; {probe}; peak RSS "
              f"{peak.max_mib:.0f} MiB", flush=True)


def first_coast_import(srv, settle_s: float = 20.0) -> None:
    """Point 2: the first coast import of a fresh server (the land mask's first load),
    after `settle_s` of idle (printed: a fresh server loads its compiled kernels in a
    thread meanwhile, planner/kernels.py, which is not the import's doing)."""
    with HealthProbe(srv.url) as probe:
        time.sleep(settle_s)
    print(f"[2] before it, the fresh server idle for its first {settle_s:g} s: {probe}",
          flush=True)
    main0, all0 = srv.rss(main=True), srv.rss()
    with HealthProbe(srv.url) as probe, Peak(srv.rss) as peak:
        t0 = time.perf_counter()
        r = httpx.post(srv.url + "/api/scenarios/coast", timeout=600, json={
            "bbox": [15, 43.5, 15.7, 44.1], "size": 100, "resolution": 1})
        dt = time.perf_counter() - t0
    print(f"[2] first POST /api/scenarios/coast (Kornati, 100 m at 1 m): {r.status_code} in "
          f"{dt:.1f} s; {probe}; server process RSS {main0 / 2**20:.0f} -> "
          f"{srv.rss(main=True) / 2**20:.0f} MiB, with its workers {all0 / 2**20:.0f} -> "
          f"{srv.rss() / 2**20:.0f} MiB (peak {peak.max_mib:.0f}; the coast worker is "
          "retired after 300 s idle)", flush=True)


def long_runs(srv, seeds: int, wait_job: Callable[[str, str], dict]) -> str:
    """Points 4 and 3: the issue's long job (convergence, A* at u_max 0.01 and dt 0.01,
    3,600 s), its store growth; then reading its run 0, alone, 8 at once, and whole."""
    sc = httpx.get(f"{srv.url}/api/scenarios/convergence", timeout=30).json()
    sc["simulation"]["max_time"] = 3600
    sc["planner"] = {"name": LONG["planner"], "params": LONG["params"]}
    body = {"scenario": sc, "seeds": list(range(seeds))}
    big = {**body, "seeds": list(range(1000))}
    t0 = time.perf_counter()
    r = httpx.post(srv.url + "/api/jobs", json=big, timeout=120)
    print(f"[4] the same job with 1,000 seeds: {r.status_code} in {time.perf_counter() - t0:.2f}"
          f" s: {r.json()['detail'][:150]}", flush=True)
    before = store_mib(srv.data_dir, checkpoint=True), store_used_mib(srv.data_dir)
    t0 = time.perf_counter()
    r = httpx.post(srv.url + "/api/jobs", json=body, timeout=120)
    r.raise_for_status()
    job_id = r.json()["id"]
    job = wait_job(srv.url, job_id)
    took = time.perf_counter() - t0
    files = store_mib(srv.data_dir, checkpoint=True) - before[0]
    used = store_used_mib(srv.data_dir) - before[1]
    print(f"[4] {len(json.dumps(body))}-byte job ({seeds} run(s) of 3,600 s at dt 0.01): "
          f"{job['status']} in {took:.0f} s; the store's pages grew {used:.1f} MiB "
          f"({used / seeds:.1f} MiB a run), its files {files:.1f} MiB after a checkpoint",
          flush=True)
    url = f"{srv.url}/api/jobs/{job_id}/runs/0"
    with HealthProbe(srv.url) as probe:
        t0 = time.perf_counter()
        r = httpx.get(url, timeout=600)
        dt = time.perf_counter() - t0
    page = r.json()["trajectory_page"]
    print(f"[3] GET .../runs/0 of {page['samples']:,} samples: {r.status_code}, "
          f"{len(r.content) / 1e6:.2f} MB ({page['limit']} samples) in {dt * 1000:.0f} ms; "
          f"{probe}", flush=True)
    answers: list[int] = []

    def read() -> None:
        answers.append(httpx.get(url, timeout=600).status_code)

    with HealthProbe(srv.url) as probe, Peak(lambda: srv.rss(main=True)) as peak:
        t0 = time.perf_counter()
        readers = [threading.Thread(target=read) for _ in range(8)]
        for t in readers:
            t.start()
        for t in readers:
            t.join()
        dt = time.perf_counter() - t0
    print(f"[3] 8 at once: {sorted(answers)} in {dt:.2f} s; {probe}; the server process's "
          f"peak RSS {peak.max_mib:.0f} MiB (from {peak.values[0] / 2**20:.0f})", flush=True)
    with HealthProbe(srv.url) as probe, httpx.Client(timeout=600) as http:
        t0, n, pages, nxt = time.perf_counter(), 0, 0, url + "?limit=20000"
        while nxt:
            got = http.get(nxt).json()
            n += len(got["trajectory"]["t"])
            pages += 1
            nxt = got["trajectory_page"]["next"] and srv.url + got["trajectory_page"]["next"]
        dt = time.perf_counter() - t0
    print(f"[3] the whole trajectory a page of 20,000 at a time: {n:,} samples in {pages} pages, "
          f"{dt:.1f} s; {probe}", flush=True)
    return job_id


def outside_lock(srv, hold_s: float = 25.0) -> None:
    """Point 5: another program holds the store's write lock (BEGIN EXCLUSIVE)."""
    sc = httpx.get(f"{srv.url}/api/scenarios/convergence", timeout=30).json()
    queued = httpx.post(srv.url + "/api/jobs", json={"scenario": sc, "seeds": list(range(50))},
                        timeout=60).json()["id"]
    other = sqlite3.connect(srv.data_dir / "jobs.sqlite3", isolation_level=None,
                            check_same_thread=False)
    other.execute("BEGIN EXCLUSIVE")
    held = threading.Timer(hold_s, lambda: other.execute("COMMIT"))
    held.start()
    answers = {}
    try:
        with HealthProbe(srv.url) as probe:
            for name, call in (("POST", lambda: httpx.post(
                    srv.url + "/api/jobs", json={"scenario": "convergence"}, timeout=120)),
                               ("DELETE", lambda: httpx.delete(
                                   f"{srv.url}/api/jobs/{queued}", timeout=120))):
                t0 = time.perf_counter()
                r = call()
                answers[name] = (r.status_code, r.headers.get("retry-after"),
                                 time.perf_counter() - t0)
    finally:
        held.join()
        other.close()
    shown = "; ".join(f"{k} {s} (Retry-After {ra}) in {dt:.1f} s" for k, (s, ra, dt)
                      in answers.items())
    print(f"[5] with the write lock held from outside for {hold_s:g} s: {shown}; {probe}",
          flush=True)
    httpx.delete(f"{srv.url}/api/jobs/{queued}", timeout=60)


def wide_sweep(srv) -> None:
    """Point 9: a sweep of 1,000 and 5,000 metadata keys."""
    for n in (1000, 5000):
        body = {"scenario": "convergence",
                "sweep": {f"metadata.k{i}": [i] for i in range(n)}}
        with HealthProbe(srv.url) as probe:
            t0 = time.perf_counter()
            r = httpx.post(srv.url + "/api/jobs", json=body, timeout=600)
            dt = time.perf_counter() - t0
        print(f"[9] a sweep of {n:,} metadata.kN keys ({len(json.dumps(body)) / 1e3:.0f} kB): "
              f"{r.status_code} in {dt:.2f} s; {probe}", flush=True)
        if r.status_code == 202:
            httpx.delete(f"{srv.url}/api/jobs/{r.json()['id']}", timeout=60)
