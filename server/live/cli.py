"""`auv-sandbox serve`: the REST API and the live view in one process."""

from __future__ import annotations

import argparse
import sys


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="start the live sandbox in the browser (and the REST API)")
    p.add_argument("--scenario", metavar="NAME|FILE", default="narrow-waterway",
                   help="the world every new browser tab opens with (default: %(default)s)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s)")
    p.add_argument("--port", type=int, default=8000, help="HTTP port (default: %(default)s)")
    p.add_argument("--viser-port", type=int, default=8080,
                   help="live view websocket port (default: %(default)s; the next free one "
                        "if busy)")
    p.add_argument("--max-sessions", type=int, default=16,
                   help="browser tabs served at once (default: %(default)s)")
    p.add_argument("--idle-minutes", type=float, default=30.0,
                   help="close a tab's session after this long without use (default: "
                        "%(default)s)")
    p.add_argument("--fps", type=float, default=12.5,
                   help="map updates per second sent to each tab (default: %(default)s; "
                        "software-rendered browsers redraw the whole map on each)")
    p.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from planner.contract.scenario import ScenarioError, load_scenario
    from server.live.app import Live, build_app

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print("auv-sandbox serve: error: " + "; ".join(exc.errors), file=sys.stderr)
        return 2
    from planner.cli import UsageError
    from server.cli import load_settings
    from server.jobs.preflight import problems

    args.workers = args.data_dir = args.dask_scheduler = None  # from AUV_* only
    settings = None
    try:
        settings = load_settings(args)  # with args.host: the Host names the API accepts
        bad = problems(settings, args.host, args.port)
    except UsageError as exc:
        bad = [str(exc)]
    if bad:
        print("auv-sandbox serve: error: " + "; ".join(bad), file=sys.stderr)
        return 2
    shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
    url = f"http://{shown}:{args.port}"

    def ready(live: Live) -> None:
        # after viser's own box (its websocket port: nothing to open there), ours, last
        sys.stderr.flush()
        sys.stdout.flush()
        bar = "=" * 78
        print(f"{bar}\nAUV sandbox: open {url}/  (live view on port {live.server.port}, "
              f"API docs at {url}/docs)\n  Open the first address in a browser; the box "
              f"above is the live view's websocket, used by that page.\n{bar}", flush=True)

    # Compile the MPC kernel (or load it from numba's cache) in a child process while the
    # server starts, so the first Play does not wait for it; it ends by itself.
    import subprocess

    subprocess.Popen([sys.executable, "-m", "planner.planners.warm"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    live = Live(scenario, args.host, args.viser_port, rest_url=url,
                max_sessions=args.max_sessions, idle_timeout_s=60 * args.idle_minutes,
                fps=min(max(args.fps, 1.0), 60.0),
                on_ready=ready)
    app = build_app(live, settings)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0
