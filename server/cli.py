"""`auv-sandbox api`: the REST API on uvicorn. Registered through the entry-point group
`auv_sandbox.commands`, so the planner library never imports the server."""

from __future__ import annotations

import argparse
from typing import Any


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a port number") from None
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError(f"{port} is not in 1..65535")
    return port


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if not 1 <= n <= 64:
        raise argparse.ArgumentTypeError(f"{n} is not in 1..64")
    return n


def add_commands(sub: Any) -> None:
    p = sub.add_parser("api", help="start the REST API (FastAPI on uvicorn)",
                       description="Start the REST API. Settings come from AUV_* environment "
                       "variables (see docs/api.md); the options below override them.")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: "
                   "127.0.0.1; use 0.0.0.0 to serve other machines)")
    p.add_argument("--port", type=_port, default=8000, help="TCP port (default: 8000)")
    p.add_argument("--workers", type=_workers, help="worker processes (AUV_WORKERS)")
    p.add_argument("--data-dir", help="folder of the job store (AUV_DATA_DIR)")
    p.add_argument("--dask-scheduler", metavar="ADDRESS",
                   help="run jobs on this Dask scheduler (AUV_DASK_SCHEDULER)")
    p.add_argument("--fresh-store", action="store_true", default=None,
                   help="start with an empty job store although the last one held jobs and "
                   "is now missing or empty (AUV_FRESH_STORE)")
    p.add_argument("--log-level", default="info",
                   choices=["critical", "error", "warning", "info", "debug"])
    p.set_defaults(func=cmd_api)


def load_settings(args: argparse.Namespace):
    """Settings from the environment with the command line on top; UsageError if bad."""
    from pydantic import ValidationError

    from planner.cli import UsageError
    from server.settings import Settings

    overrides = {k: v for k, v in (("workers", args.workers), ("data_dir", args.data_dir),
                                   ("dask_scheduler", args.dask_scheduler),
                                   ("fresh_store", getattr(args, "fresh_store", None)),
                                   ("host", getattr(args, "host", None))) if v is not None}
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        lines = [f"AUV_{'_'.join(str(p) for p in e['loc']).upper()}: {e['msg']}"
                 for e in exc.errors()]
        raise UsageError("bad settings: " + "; ".join(lines)) from None


def cmd_api(args: argparse.Namespace) -> int:
    import uvicorn

    from planner.cli import UsageError
    from server.app import create_app
    from server.jobs.preflight import problems

    settings = load_settings(args)
    bad = problems(settings, args.host, args.port)
    if bad:
        raise UsageError("; ".join(bad))
    from server.warmup import Warmup

    Warmup().start()  # the kernels compile in the background; the reference runs meanwhile
    app = create_app(settings)
    print(f"auv-sandbox API on http://{args.host}:{args.port} (docs at /docs), data in "
          f"{settings.data_dir}", flush=True)
    from server.api.middleware import is_loopback
    from server.api.protocol import header_timeout_protocol

    if not is_loopback(args.host):
        print("job creation and cancellation: " + (
            "token required (AUV_API_TOKEN)" if settings.api_token else
            "open to anyone who can reach this address: AUV_API_TOKEN is not set"), flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level,
                http=header_timeout_protocol(settings.header_timeout_s))
    return 0
