"""The API as a real process: uvicorn on loopback, and SIGKILL in the middle of a job."""

from __future__ import annotations

import socket
import time

import httpx
import psutil

from tests.helpers.rest import TERMINAL, tiny


def _wait(url: str, job_id: str, until, timeout: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = httpx.get(f"{url}/api/jobs/{job_id}", timeout=5).json()
        if until(job):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} never got there: {job}")


def test_real_uvicorn_on_loopback(server_factory):
    srv = server_factory().start()
    with httpx.Client(base_url=srv.url, timeout=30) as http:
        assert http.get("/api/health").json()["executor"] == {"kind": "local", "workers": 1}
        r = http.post("/api/plan", json=tiny())
        assert r.status_code == 200 and r.json()["metrics"]["reached"] is True
        r = http.post("/api/jobs", json={"scenario": tiny(), "seeds": [0, 1]})
        assert r.status_code == 202
        job = _wait(srv.url, r.json()["id"], lambda j: j["status"] in TERMINAL)
        assert job["status"] == "succeeded"
        assert http.get("/api/nope").headers["content-type"] == "application/problem+json"
        # the API answers while a job runs: 20 reads, each answered before the job ends
        job_id = http.post("/api/jobs", json={"scenario": tiny(), "seeds": list(range(30))}
                           ).json()["id"]
        _wait(srv.url, job_id, lambda j: j["status"] == "running")
        seen = [http.get(f"/api/jobs/{job_id}").json() for _ in range(20)]
        assert all(j["status"] == "running" for j in seen), [j["status"] for j in seen]
        assert seen[-1]["progress"]["done"] < 30
        assert http.delete(f"/api/jobs/{job_id}").json()["status"] == "cancelled"


def test_sigkill_mid_job_loses_no_finished_run(server_factory, tmp_path):
    srv = server_factory(tmp_path).start()
    seeds = list(range(30))  # ~6 s of runs: the kill lands mid-job
    job_id = httpx.post(f"{srv.url}/api/jobs", json={"scenario": tiny(), "seeds": seeds},
                        timeout=10).json()["id"]
    _wait(srv.url, job_id, lambda j: j["progress"]["succeeded"] >= 3
          and j["progress"]["running"] >= 1)
    before = httpx.get(f"{srv.url}/api/jobs/{job_id}/results", timeout=10).json()["runs"]
    finished = {r["index"]: r for r in before if r["status"] == "succeeded"}
    trajectories = {i: httpx.get(f"{srv.url}/api/jobs/{job_id}/runs/{i}", timeout=10).json()
                    ["trajectory"] for i in sorted(finished)[:3]}
    workers = psutil.Process(srv.proc.pid).children(recursive=True)
    assert workers, "the pool should have a worker process"
    srv.kill()  # SIGKILL: no shutdown code runs

    # the orphaned workers notice their parent is gone and exit by themselves
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive

    srv2 = server_factory(tmp_path).start()
    job = _wait(srv2.url, job_id, lambda j: j["status"] in TERMINAL)
    assert job["status"] == "succeeded", job
    assert job["progress"]["done"] == len(seeds)
    after = {r["index"]: r for r in
             httpx.get(f"{srv2.url}/api/jobs/{job_id}/results", timeout=10).json()["runs"]}
    for i, run in finished.items():
        assert after[i]["metrics"] == run["metrics"]
        assert after[i]["finished_at"] == run["finished_at"]  # kept, not run again
        assert after[i]["attempts"] == 1
    for i, traj in trajectories.items():
        again = httpx.get(f"{srv2.url}/api/jobs/{job_id}/runs/{i}", timeout=10).json()
        assert again["trajectory"] == traj
    rerun = [r for r in after.values() if r["note"] and "interrupted" in r["note"]]
    assert rerun, "the run in flight at the kill should have been run again"
    assert all(r["status"] == "succeeded" and r["attempts"] == 2 for r in rerun)


def _pool_worker(server: psutil.Process) -> psutil.Process | None:
    for p in server.children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.NoSuchProcess:
            continue
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            return p
    return None


def test_a_server_killed_while_its_first_worker_starts_leaves_no_process(server_factory):
    """SIGKILL right after the first job is submitted, while the pool's worker is still
    importing the library: the worker (and the resource tracker it keeps alive) exits by
    itself instead of living on with PPID 1 (issue 20, point 6)."""
    srv = server_factory().start()
    server = psutil.Process(srv.proc.pid)
    assert _pool_worker(server) is None  # spawned on the first submission
    httpx.post(f"{srv.url}/api/jobs", json={"scenario": tiny()}, timeout=10)
    deadline = time.monotonic() + 30
    while (worker := _pool_worker(server)) is None:
        assert time.monotonic() < deadline, "no pool worker was started"
        time.sleep(0.005)
    family = server.children(recursive=True)
    srv.kill()
    _, alive = psutil.wait_procs([worker, *family], timeout=20)
    assert not alive, [(p.pid, p.cmdline()) for p in alive]


def _read_until_closed(sock: socket.socket) -> bytes:
    out = b""
    while chunk := sock.recv(4096):
        out += chunk
    return out


def _read_response(sock: socket.socket) -> bytes:
    """One whole response (headers and its content-length of body), nothing more."""
    out = b""
    while b"\r\n\r\n" not in out:
        byte = sock.recv(1)
        assert byte, f"closed after {out!r}"
        out += byte
    head = out.decode("latin-1").lower()
    length = int(head.split("content-length:")[1].split("\r\n")[0])
    body = b""
    while len(body) < length:
        chunk = sock.recv(length - len(body))
        assert chunk, f"closed after {out + body!r}"
        body += chunk
    return out + body


def test_connections_that_never_finish_their_headers_are_closed(server_factory):
    """Point 11 of issue 20: a connection that sends part of a request line and headers,
    or nothing at all, is answered 408 and closed after AUV_HEADER_TIMEOUT_S; the server
    goes on answering (with uvicorn's defaults both stayed open forever)."""
    srv = server_factory(AUV_HEADER_TIMEOUT_S="1").start()
    silent = socket.create_connection(("127.0.0.1", srv.port))
    partial = socket.create_connection(("127.0.0.1", srv.port))
    partial.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
    kept = socket.create_connection(("127.0.0.1", srv.port))  # a whole request, then part
    kept.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    for s in (silent, partial, kept):
        s.settimeout(30)  # a bound of the test: the server closes each within about 1 s
    first = _read_response(kept)
    assert first.startswith(b"HTTP/1.1 200 ")
    kept.sendall(b"GET /api/health HT")
    for s in (silent, partial):
        answer = _read_until_closed(s)
        assert answer.startswith(b"HTTP/1.1 408 "), answer
        s.close()
    answer = _read_until_closed(kept)
    assert answer.startswith(b"HTTP/1.1 408 "), answer
    kept.close()
    with httpx.Client(base_url=srv.url, timeout=10) as http:  # and it still answers
        assert http.get("/api/health").json()["status"] == "ok"
