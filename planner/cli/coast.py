"""`auv-sandbox import-coast`: a real coastline as a scenario (planner.worlds.coast).

Kept apart from the library so that `auv-sandbox --help` imports nothing heavy: the
land mask and numpy load only when the command runs.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import TextIO


class StageProgress:
    """Prints each stage to `stream` with the time since the start; on a terminal, a
    ticking clock while the land mask loads (it gives no progress of its own)."""

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, message: str) -> None:
        self.close()
        print(f"[{time.monotonic() - self.t0:5.1f} s] {message}", file=self.stream, flush=True)
        if message.startswith("loading") and self.stream.isatty():
            self._stop.clear()
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            print(f"\r  ... {time.monotonic() - self.t0:5.1f} s", end="", file=self.stream,
                  flush=True)

    def close(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
            self._thread = None
            print(file=self.stream)


def _xy(spec: str | None, flag: str) -> tuple[float, float] | None:
    from planner.cli.common import UsageError

    if spec is None:
        return None
    try:
        x, y = (float(v) for v in spec.split(","))
    except ValueError:
        raise UsageError(f"{flag} {spec!r}: expected X,Y in metres") from None
    return x, y


def cmd_import_coast(args: argparse.Namespace) -> int:
    from planner.cli.common import UsageError
    from planner.cli.comparison import _write_scenario
    from planner.worlds.coast import CoastError, import_coast

    start, goal = _xy(args.start, "--start"), _xy(args.goal, "--goal")
    depth = None
    if args.depth is not None:  # a 3D world on the shelf model (planner/worlds/coast_depth.py)
        from planner.worlds.coast_depth import ShelfDepth

        depth = ShelfDepth(args.depth, args.depth_resolution, args.shore_depth, args.slope,
                           args.start_z, args.goal_z)
    progress = StageProgress()
    try:
        sc = import_coast(args.bbox, size=args.size, resolution=args.resolution, start=start,
                          goal=goal, sensing=args.sensing, progress=progress, cell=args.cell,
                          name=args.name, clearance=args.clearance, depth=depth)
    except CoastError as exc:
        flag = {"extra": "", "clearance": "--clearance: "}.get(exc.field, f"--{exc.field}: ")
        raise UsageError(f"{flag}{exc.message}") from None
    finally:
        progress.close()
    _write_scenario(sc, args.out)
    if args.out:
        print(f"start ({sc.start.x:g}, {sc.start.y:g}), goal ({sc.goal.x:g}, {sc.goal.y:g}), "
              f"route through open water about {sc.metadata['route_estimate_m']:g} m")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("import-coast", help="a real coastline (GSHHG shorelines) as a scenario",
                       description="Sample the GSHHG full-resolution shorelines in a "
                       "longitude/latitude box onto a square map (needs the optional "
                       "extra: pip install 'auv-sandbox[coast]').")
    p.add_argument("--bbox", required=True, metavar="WEST,SOUTH,EAST,NORTH",
                   help="the box in degrees, e.g. 15.0,43.5,15.7,44.1 (Kornati)")
    p.add_argument("--size", type=float, default=100.0,
                   help="side of the square map, m (default 100)")
    p.add_argument("--resolution", type=float, default=0.5, help="field grid, m (default 0.5)")
    p.add_argument("--cell", type=float, default=None,
                   help="land raster cell, m (default: twice the resolution)")
    p.add_argument("--start", metavar="X,Y", help="start in metres (default: picked, see "
                   "--clearance)")
    p.add_argument("--goal", metavar="X,Y", help="goal in metres (default: picked)")
    p.add_argument("--clearance", type=float, default=2.0,
                   help="picked start and goal lie this far from land, joined by water "
                   "that keeps it, m (default 2)")
    p.add_argument("--sensing", choices=("local", "global"), default="local")
    p.add_argument("--name", default="coast", help="the scenario's name (default coast)")
    p.add_argument("--out", metavar="FILE", help="write here (default: print)")
    d = p.add_argument_group("depth (a 3D world: docs/depth.md)")
    d.add_argument("--depth", type=float, metavar="M", help="the map's bottom, M metres "
                   "below the surface; the seabed deepens from the shore (default: 2D)")
    d.add_argument("--depth-resolution", type=float, metavar="M",
                   help="vertical grid cell, m (default: --resolution)")
    d.add_argument("--shore-depth", type=float, default=2.0,
                   help="water depth at the shoreline, m (default 2)")
    d.add_argument("--slope", type=float, default=0.5,
                   help="metres deeper per metre offshore (default 0.5)")
    d.add_argument("--start-z", type=float, metavar="Z", help="start's height, m, up "
                   "positive (default: halfway down its water column)")
    d.add_argument("--goal-z", type=float, metavar="Z", help="goal's height (default: "
                   "halfway down its water column)")
    p.set_defaults(func=cmd_import_coast)
