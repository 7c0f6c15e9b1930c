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
    p.add_argument("--max-sessions", type=int, default=40,
                   help="browser tabs served at once (default: %(default)s)")
    p.add_argument("--live-memory-mb", type=float, default=None, metavar="MB",
                   help="memory the live sessions may take together, estimated from their "
                        "worlds' grids and runs (default: half the machine's memory)")
    p.add_argument("--idle-minutes", type=float, default=30.0,
                   help="close a tab's session after this long without use (default: "
                        "%(default)s)")
    p.add_argument("--fps", type=float, default=12.5,
                   help="map updates per second sent to each tab (default: %(default)s; "
                        "software-rendered browsers redraw the whole map on each)")
    p.set_defaults(func=cmd_serve)


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from planner.contract.scenario import ScenarioError
    from server.live.app import Live, build_app

    try:
        scenario = default_world(args.scenario)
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
    urls = serve_urls(args.host, args.port)
    url = urls[0]

    def ready(live: Live) -> None:
        # after viser's own box (its websocket port: nothing to open there), ours, last
        sys.stderr.flush()
        sys.stdout.flush()
        print(banner(urls, live.server.port, settings), flush=True)

    # The kernels compile in a child process while the server already answers, on the
    # reference code meanwhile (the same results): no compile before the URL answers.
    from server.warmup import Warmup

    warmup = Warmup().start()
    live = Live(scenario, args.host, args.viser_port, rest_url=url,
                max_sessions=args.max_sessions, idle_timeout_s=60 * args.idle_minutes,
                fps=min(max(args.fps, 1.0), 60.0),
                on_ready=ready, warmup=warmup, memory_mb=args.live_memory_mb)
    app = build_app(live, settings)
    from server.api.protocol import header_timeout_protocol  # 408 for unfinished headers

    # a stop waits at most 2 s for open requests (the light follow pages' streams)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning",
                http=header_timeout_protocol(settings.header_timeout_s),
                timeout_graceful_shutdown=2)
    return 0


def default_world(name_or_path: str):
    """`--scenario`: a bundled name is the bundled world, even when a file of that name
    sits in the working directory (pass ./NAME for the file); anything else is a path."""
    from planner.contract.scenario import bundled_names, load_scenario
    from server.api.bundled import bundled

    if name_or_path in bundled_names():
        return bundled(name_or_path)
    return load_scenario(name_or_path)


def serve_urls(host: str, port: int) -> list[str]:
    """The addresses to open: this machine's first, then, bound beyond loopback, every
    one a machine on the network can type (each non-loopback address, the host name)."""
    from server.api.middleware import WILDCARD_BINDS, is_loopback, lan_names

    local = "127.0.0.1" if host in WILDCARD_BINDS or is_loopback(host) else host
    names = [local] + [n for n in lan_names(host) if n != local]
    return [f"http://{f'[{n}]' if ':' in n else n}:{port}" for n in names]


def banner(urls: list[str], viser_port: int, settings) -> str:
    bar = "=" * 78
    lines = [bar, f"AUV sandbox: open {urls[0]}/  (live view on port {viser_port}, API "
                  f"docs at {urls[0]}/docs)"]
    if len(urls) > 1:
        lines.append("  From other machines on the network, any of:")
        lines += [f"    {u}/" for u in urls[1:]]
        token = settings is not None and settings.api_token is not None
        lines.append("  Creating jobs (REST, 'Send to REST'): " + (
            "needs the token (AUV_API_TOKEN)" if token else
            "open to anyone who reaches this address (AUV_API_TOKEN is not set)"))
    lines.append("  Open an address above in a browser; the box before is the live view's "
                 "websocket, used by that page.")
    lines.append(bar)
    return "\n".join(lines)
