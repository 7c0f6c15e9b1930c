"""The live view's "Send to REST": the job service called in-process, under the same
token rule as any other client, and the job's progress watched until it ends.

`InProcessJobs(app)` calls `submit_job` (what `POST /api/jobs` calls, with the same
validation and limits) after `require_token` (what the route depends on): with
AUV_API_TOKEN set, a tab must give the token like any HTTP client. `status(job_id)` is
`GET /api/jobs/{id}` in-process. `watch(...)` polls it (bounded) and says each change;
`job_markdown(job, base)` writes it as the panel shows it: status, progress and, once
ended, a table of the runs with links to the JSON and CSV results.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from fastapi import FastAPI

WATCH_PERIOD_S = 1.0
WATCH_LIMIT_S = 4 * 3600.0  # a watch ends after this long whatever the job does
TERMINAL = ("succeeded", "failed", "cancelled")


class InProcessJobs:
    """`jobs(body, token=None) -> job` as `POST /api/jobs` answers it (ProblemError on a
    refused body or a missing token); `jobs.status(job_id) -> job` with its results once
    it has ended."""

    def __init__(self, app: FastAPI):
        self.app = app

    @property
    def needs_token(self) -> bool:
        return self.app.state.settings.api_token is not None

    def __call__(self, body: dict[str, Any], token: str | None = None) -> dict[str, Any]:
        from server.api.deps import require_token
        from server.api.models import JobCreate
        from server.api.routes.jobs import job_public, submit_job

        st = self.app.state
        require_token(st.settings, f"Bearer {token}" if token else None)
        job_id, _ = submit_job(JobCreate.model_validate(body), st.store, st.runner,
                               st.settings)
        return job_public(st.store.get_job(job_id)).model_dump(mode="json")

    def status(self, job_id: str) -> dict[str, Any]:
        from server.api.routes.jobs import job_public

        st = self.app.state
        return job_public(st.store.get_job(job_id), st.store).model_dump(mode="json")


def _num(v: Any, fmt: str) -> str:
    return format(v, fmt) if isinstance(v, int | float) and math.isfinite(v) else "-"


def job_markdown(job: dict[str, Any], base: str) -> str:
    """The job as the panel shows it (`base`: the API's address as this browser reaches
    it, e.g. http://192.0.2.2:8000)."""
    jid, st, p = job["id"], job["status"], job["progress"]
    links = job["links"]
    head = f"Job **{jid}**: **{st}** ({p['done']}/{p['total']} runs done)"
    if st not in TERMINAL:
        return f"{head}. [status]({base}{links['self']})"
    rows = ["| run | planner | status | time (s) | min clearance (m) | path (m) |",
            "| --- | --- | --- | --- | --- | --- |"]
    for r in job.get("results") or []:
        m = r.get("metrics") or {}
        status = m.get("status") or r["status"]
        rows.append(f"| {r['index']} | {r['planner']} | {status} | "
                    f"{_num(m.get('travel_time'), '.1f')} | "
                    f"{_num(m.get('min_clearance'), '.2f')} | "
                    f"{_num(m.get('path_length'), '.1f')} |")
    err = f"\n\n{job['error']}" if job.get("error") else ""
    return (f"{head}.{err}\n\n" + "\n".join(rows) +
            f"\n\n[results (JSON)]({base}{links['results']}) · "
            f"[results (CSV)]({base}{links['csv']})")


def watch(status: Callable[[str], dict[str, Any]], job_id: str,
          on_change: Callable[[dict[str, Any]], None], stop: Callable[[], bool],
          period_s: float = WATCH_PERIOD_S, limit_s: float = WATCH_LIMIT_S,
          clock: Callable[[], float] = time.monotonic) -> threading.Thread:
    """A daemon thread polling `status(job_id)` every `period_s` until the job ends,
    `stop()` is true or `limit_s` passed; `on_change(job)` on every change of status or
    progress (and once at the end)."""
    def run() -> None:
        end, last = clock() + limit_s, None
        while not stop() and clock() < end:
            try:
                job = status(job_id)
            except Exception as exc:  # the store closed (shutdown) or the job was removed
                on_change({"id": job_id, "status": "unknown", "error": str(exc)})
                return
            key = (job["status"], job["progress"]["done"])
            if key != last:
                last = key
                on_change(job)
            if job["status"] in TERMINAL:
                return
            time.sleep(period_s)

    th = threading.Thread(target=run, name=f"job-watch-{job_id}", daemon=True)
    th.start()
    return th


def send(view: Any) -> None:
    """The "Send to REST" button of one tab (`server.live.view.ClientView`): queue its
    world with its planners as a batch job, under the token rule, and show the job's
    status in the panel until it ends, with its results."""
    from server.live.links import api_base, handshake

    live, panel = view.live, view.panel
    jobs = live.submit_job
    if jobs is None:
        panel.rest_md.content = "No REST API in this process."
        return
    token_in = getattr(panel, "token_in", None)
    token = (token_in.value.strip() if token_in is not None else "") or view.api_token
    try:
        job = jobs(view.session.job_request(), token or None)
    except Exception as exc:  # a refusal of the job service (401, 413, 422), in words
        detail = getattr(exc, "detail", None) or str(exc)
        if getattr(exc, "status", None) == 401:
            detail = ("this server needs its API token (AUV_API_TOKEN) to create jobs: "
                      "enter it in 'API token' above")
        panel.rest_md.content = f"The REST API refused the job: {detail}"[:400]
        return
    if token:  # accepted: kept for this tab, not shown on the page any more
        view.api_token = token
        if token_in is not None:
            token_in.value = ""
    base = api_base(handshake(live.server, view.client.client_id), live.rest_url)
    status = getattr(jobs, "status", None)

    def show(j: dict[str, Any]) -> None:
        if "progress" not in j:
            panel.rest_md.content = f"Job **{j['id']}**: status unknown ({j.get('error')})"
            return
        panel.rest_md.content = job_markdown(j, base)

    show(job)
    if status is not None:
        watch(status, job["id"], show, lambda: view.closed)
