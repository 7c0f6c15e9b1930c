"""Server settings, read from `AUV_*` environment variables (pydantic-settings).

Every limit the API enforces lives here, so an operator can raise or lower it without
touching code: `AUV_MAX_GRID_CELLS=1000000 auv-sandbox api`.
"""

from __future__ import annotations

import os
from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


def default_data_dir() -> Path:
    """The user's data directory for this program (e.g. ~/.local/share/auv-sandbox)."""
    import platformdirs

    return Path(platformdirs.user_data_dir("auv-sandbox", appauthor=False))


class Settings(BaseSettings):
    """Settings of the REST API; each field is the env var `AUV_<NAME>`."""

    model_config = SettingsConfigDict(env_prefix="AUV_", frozen=True, extra="ignore")

    data_dir: Path = Field(default_factory=default_data_dir,
                           description="Folder of the SQLite job store (jobs.sqlite3).")
    workers: int = Field(default_factory=lambda: min(2, os.cpu_count() or 1), ge=1, le=64,
                         description="Worker processes of the local pool.")
    dask_scheduler: str | None = Field(
        None, description="Address of a Dask scheduler (tcp://host:8786); when set, runs go "
        "to that cluster instead of the local pool.")

    host: str = Field("127.0.0.1", description="Address the server is bound to (set by "
                      "`auv-sandbox api --host`); its names are the accepted Host headers.")
    allowed_hosts: str = Field(
        "", description="More accepted Host header names, comma-separated (a reverse proxy's "
        "public name); '*' accepts any (turns the DNS-rebinding guard off).")
    api_token: SecretStr | None = Field(
        None, description="When set, creating and cancelling jobs need 'Authorization: "
        "Bearer <token>'. Meant for a server bound beyond loopback.")

    max_request_bytes: int = Field(2 * 1024 * 1024, ge=1024,
                                   description="Largest accepted request body in bytes.")
    max_grid_cells: int = Field(250_000, ge=1, description="Field grid nodes per scenario.")
    max_obstacles: int = Field(500, ge=0, description="Obstacles per scenario.")
    max_vertices: int = Field(20_000, ge=0,
                              description="Polygon vertices plus raster cells per scenario.")
    max_planners: int = Field(8, ge=1, description="Distinct planners in one job.")
    max_runs_per_job: int = Field(1000, ge=1, description="Runs in one job.")
    max_job_bytes: int = Field(
        100 * 1024 * 1024, ge=1024, description="Work of one job in scenario bytes: the sum "
        "over its runs of the run's scenario size as JSON (runs x scenario size).")
    max_job_cells: int = Field(
        100_000_000, ge=1, description="Work of one job in grid nodes: the sum over its runs "
        "of the run's field grid nodes.")
    max_sim_steps: int = Field(2_000_000, ge=1, description="simulation.max_time / "
                               "simulation.dt of any run (dynamics steps).")
    max_sim_time: float = Field(3600.0, gt=0, description="simulation.max_time of a job run, s.")

    plan_max_sim_time: float = Field(600.0, gt=0,
                                     description="simulation.max_time of POST /api/plan, s.")
    plan_max_grid_cells: int = Field(100_000, ge=1,
                                     description="Field grid nodes of POST /api/plan.")
    plan_timeout_s: float = Field(120.0, gt=0, description="Wall time of POST /api/plan, s.")
    fields_max_grid_cells: int = Field(250_000, ge=1,
                                       description="Grid nodes of GET/POST /api/fields.")
    fields_workers: int = Field(1, ge=1, le=16, description="Processes that compute "
                                "/api/fields (apart from the job workers).")
    fields_concurrency: int = Field(2, ge=1, le=64, description="Field requests computed or "
                                    "waiting at once; more get 503 with Retry-After.")
    fields_timeout_s: float = Field(120.0, gt=0, description="Wall time of one /api/fields "
                                    "request, s.")

    run_timeout_s: float = Field(900.0, gt=0,
                                 description="Wall time after which a job run is failed, s.")
    max_run_attempts: int = Field(2, ge=1, description="Tries of a run interrupted by a "
                                  "server restart or a lost worker before it is failed.")
    page_size_max: int = Field(100, ge=1, description="Largest `limit` of GET /api/jobs.")

    # -- results, the store and connections (issue 20) --------------------------------
    max_run_result_bytes: int = Field(
        32 * 2**20, ge=64 * 1024, description="What one run may store: its metrics and its "
        "trajectory (8 bytes a value); a longer trajectory is kept thinned to fit.")
    max_job_result_bytes: int = Field(
        4 * 2**30, ge=1024 * 1024, description="Results one job may store, estimated at "
        "submission from each run's max_time / dt (at most AUV_MAX_RUN_RESULT_BYTES a run).")
    max_json_values: int = Field(
        100_000, ge=1000, description="Values (numbers, strings, keys' values, items) in "
        "one JSON request body; bounds the cost of decoding and validating it.")
    store_wait_s: float = Field(3.0, gt=0, le=60, description="Longest a write waits for "
                                "the job store's lock (held from outside); then 503 with "
                                "Retry-After, nothing written.")
    fresh_store: bool = Field(False, description="Start with an empty job store although "
                              "the last one held jobs and is now missing or empty.")
    header_timeout_s: float = Field(10.0, gt=0, le=3600, description="A connection that has "
                                    "not sent a request's headers within this time is "
                                    "closed (408).")

    @property
    def db_path(self) -> Path:
        return self.data_dir / "jobs.sqlite3"
