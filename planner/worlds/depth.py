"""3D worlds for the "over or around" study (issue 22, docs/depth.md) and the 2D world
a 3D one holds at a depth.

`over_or_around(kind, seed)`: a 100 m x 60 m x 16 m world (1 m cells and layers, local
sensing) with start (5, 30) and goal (95, 30) at 8 m depth and one obstacle across the
straight route that stands above that depth:
- `mount`: a seamount (planner/world/seabed.py) of foot radius 10-28 m whose summit lies
  1-7 m below the surface, centred within 8 m (x) and 6 m (y) of the route's middle;
- `wall`: a 2 m thick wall across the route, 10-56 m long (the map is 60 m wide),
  rising from the flat seabed at 16 m to 1-7 m below the surface.
Going over costs the climb and a narrower gap under the surface (the headroom, the
summit's or top's depth); going around costs the detour, which grows with the radius or
the length. The parameters are drawn uniformly from `seed` and kept in `metadata`.

`slice_at(scenario, z)`: the 2D world at height z: the obstacles whose vertical extent
holds z (full-height ones always; moving ones by their extent at t = 0), the seabed
where it rises above z as a raster of `cell`-metre cells (a cell blocked when the seabed
at its centre lies at or above z), the same start, goal, sensing, planner and
simulation; what a 2D planner plans in when the vehicle keeps the start's depth.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.contract.scenario import Scenario, parse_scenario

KINDS = ("mount", "wall")
WIDTH, HEIGHT, BOTTOM = 100.0, 60.0, -16.0
START_Z = -8.0
HEADROOM = (1.0, 7.0)  # m below the surface: the obstacle's top
MOUNT_RADIUS = (10.0, 28.0)
WALL_LENGTH = (10.0, 56.0)


def over_or_around(kind: str, seed: int) -> Scenario:
    """One generated world of the study (module docstring)."""
    if kind not in KINDS:
        raise ValueError(f"kind: one of {', '.join(KINDS)}, got {kind!r}")
    rng = np.random.default_rng([seed, 22, KINDS.index(kind)])
    headroom = float(rng.uniform(*HEADROOM))
    cy = HEIGHT / 2
    data: dict[str, Any] = {
        "format": 1, "name": f"{kind}-{seed}",
        "map": {"width": WIDTH, "height": HEIGHT, "resolution": 1.0,
                "depth": {"bottom": BOTTOM, "top": 0.0, "resolution": 1.0}},
        "start": {"x": 5.0, "y": cy, "z": START_Z, "heading": 0.0},
        "goal": {"x": 95.0, "y": cy, "z": START_Z, "tolerance": 1.0},
        "obstacles": [], "sensing": {"mode": "local", "sonar_range": 30.0},
        "simulation": {"dt": 0.01, "max_time": 300.0, "seed": seed},
    }
    if kind == "mount":
        radius = float(rng.uniform(*MOUNT_RADIUS))
        cx, cyy = 50.0 + float(rng.uniform(-8, 8)), cy + float(rng.uniform(-6, 6))
        data["seabed"] = {"kind": "seamount", "base": BOTTOM, "peak": -headroom,
                          "center": [round(cx, 3), round(cyy, 3)], "radius": round(radius, 3)}
        size = radius
    else:
        length = float(rng.uniform(*WALL_LENGTH))
        y0 = cy - length / 2 + float(rng.uniform(-1, 1)) * min(6.0, (HEIGHT - length) / 2)
        y0 = min(max(y0, 0.0), HEIGHT - length)
        data["seabed"] = {"kind": "flat", "z": BOTTOM}
        data["obstacles"] = [{"kind": "polygon", "points": [
            [49.0, round(y0, 3)], [51.0, round(y0, 3)], [51.0, round(y0 + length, 3)],
            [49.0, round(y0 + length, 3)]], "z_max": round(-headroom, 3)}]
        size = length
    data["metadata"] = {"study": "over-or-around", "kind": kind, "seed": seed,
                        "headroom_m": round(headroom, 3), "size_m": round(size, 3)}
    what = "foot radius" if kind == "mount" else "length"
    data["description"] = (f"Over or around: a {kind} ({what} {size:.1f} m) whose top is "
                           f"{headroom:.2f} m below the surface, across the route at "
                           f"{-START_Z:g} m depth.")
    return parse_scenario(data)


def slice_at(scenario: Scenario, z: float | None = None, cell: float | None = None
             ) -> Scenario:
    """The 2D world of a 3D scenario at height z (default: the start's); the seabed's
    cells of `cell` m (default: half the map's resolution)."""
    from planner.world.seabed import cached_seabed

    if not scenario.is_3d:
        raise ValueError("slice_at: a 3D world (map.depth) is needed")
    z = scenario.start.z if z is None else z
    m, d = scenario.map, scenario.map.depth
    cell = m.resolution / 2 if cell is None else cell
    data = scenario.model_dump(mode="json")
    for k in ("seabed",):
        data.pop(k, None)
    data["map"].pop("depth", None)
    for p in ("start", "goal"):
        data[p].pop("z", None)
    data["sensing"].pop("vertical_aperture", None)
    for k in ("w_max", "w_rate"):
        data["vehicle"].pop(k, None)
    cur = data["environment"].get("current")
    if cur and cur.get("kind") == "uniform":
        cur["velocity"] = cur["velocity"][:2]
    kept = []
    for o in data["obstacles"]:
        lo, hi = o.pop("z_min", None), o.pop("z_max", None)
        if (lo is None or lo <= z) and (hi is None or z <= hi):
            if o.get("velocity") is not None:
                o["velocity"] = o["velocity"][:2]
            kept.append(o)
    nx, ny = int(math.ceil(m.width / cell)), int(math.ceil(m.height / cell))
    sb = cached_seabed(scenario.seabed, m.width, m.height, d.bottom, d.top)
    xs = (np.arange(nx) + 0.5) * cell
    ys = (np.arange(ny) + 0.5) * cell
    X, Y = np.meshgrid(xs, ys[::-1])  # rows from the top, as a raster's
    rock = sb.height(X, Y) >= z
    if rock.any():
        kept.append({"kind": "raster", "origin": [0.0, 0.0], "cell": cell,
                     "rows": ["".join("#" if v else "." for v in row) for row in rock]})
    data["obstacles"] = kept
    data["name"] = f"{scenario.name}@z{z:g}"
    data["description"] = f"The 2D world of {scenario.name} at z = {z:g} m."
    return parse_scenario(data)
