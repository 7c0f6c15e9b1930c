"""Grid maps in the MovingAI benchmark `.map` format (Sturtevant 2012) as scenarios.

    type octile
    height H
    width W
    map
    <H rows of W characters, the first row at the top>

Passable: `.` `G` `S`; blocked: `@` `O` `T` `W` (water is "not passable from terrain"
in the benchmark; here it is a wall like the rest). The map becomes one `raster`
obstacle with `cell` metres per character. Start and goal default to the free cells
of the largest connected free region (4-connected, as the grid's nodes connect them)
nearest the lower-left and upper-right corners. The field grid defaults to half a cell.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import ndimage

from planner.contract.scenario import MAX_GRID_CELLS, Scenario, parse_scenario

PASSABLE = frozenset(".GS")
BLOCKED = frozenset("@OTW")
MAX_SIDE = 4000


class MapFormatError(ValueError):
    """A .map file that breaks the format; the message names the line."""


def read_map(text: str) -> np.ndarray:
    """Blocked cells (H, W), row 0 the TOP row as in the file."""
    lines = text.splitlines()
    head: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].strip().lower() != "map":
        parts = lines[k].split()
        if len(parts) == 2:
            head[parts[0].lower()] = parts[1]
        elif parts:
            raise MapFormatError(f"line {k + 1}: expected 'key value' or 'map', got {lines[k]!r}")
        k += 1
    if k == len(lines):
        raise MapFormatError("no 'map' line")
    try:
        h, w = int(head["height"]), int(head["width"])
    except (KeyError, ValueError):
        raise MapFormatError("header: needs integer 'height' and 'width'") from None
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise MapFormatError(f"header: {w} x {h} outside 1..{MAX_SIDE}")
    rows = lines[k + 1:k + 1 + h]
    if len(rows) < h:
        raise MapFormatError(f"map: {len(rows)} rows, the header says {h}")
    out = np.zeros((h, w), bool)
    for i, row in enumerate(rows):
        row = row.rstrip("\r\n")
        if len(row) != w:
            raise MapFormatError(f"line {k + 2 + i}: {len(row)} characters, width is {w}")
        bad = set(row) - PASSABLE - BLOCKED
        if bad:
            raise MapFormatError(f"line {k + 2 + i}: unknown characters {sorted(bad)}")
        out[i] = [c in BLOCKED for c in row]
    return out


def default_resolution(shape: tuple[int, int], cell: float) -> float:
    """Half a map cell, so that grid nodes sit at cell centres and a corridor one cell
    wide stays open (with nodes on the cell corners only, a node touching any blocked
    cell is blocked); a whole cell when the finer grid would exceed the size cap."""
    h, w = shape
    return cell / 2 if (2 * h + 1) * (2 * w + 1) <= MAX_GRID_CELLS else cell


def _pick(free: np.ndarray, corner: tuple[float, float]) -> tuple[int, int]:
    iy, ix = np.nonzero(free)
    d = np.hypot(iy - corner[0], ix - corner[1])
    k = int(np.argmin(d))
    return int(iy[k]), int(ix[k])


def map_scenario(blocked: np.ndarray, cell: float, name: str,
                 start: tuple[float, float] | None = None,
                 goal: tuple[float, float] | None = None,
                 resolution: float | None = None, sensing: str = "global") -> Scenario:
    """A scenario of one raster obstacle; start/goal in metres, or picked as above."""
    h, w = blocked.shape
    free = ~blocked
    if not free.any():
        raise MapFormatError("map: no passable cell")
    lab, n = ndimage.label(free)
    big = lab == (np.argmax(np.bincount(lab.ravel())[1:]) + 1)

    def centre(cell_ij: tuple[int, int]) -> tuple[float, float]:
        i, j = cell_ij  # i counts rows from the top
        return ((j + 0.5) * cell, (h - i - 0.5) * cell)

    s = start or centre(_pick(big, (h - 1, 0)))
    g = goal or centre(_pick(big, (0, w - 1)))
    rows = ["".join("#" if b else "." for b in row) for row in blocked]
    return parse_scenario({
        "format": 1, "name": name,
        "description": f"MovingAI map {name} ({w} x {h} cells of {cell} m).",
        "map": {"width": w * cell, "height": h * cell,
                "resolution": resolution or default_resolution(blocked.shape, cell)},
        "start": {"x": s[0], "y": s[1], "heading": round(math.atan2(g[1] - s[1], g[0] - s[0]), 4)},
        "goal": {"x": g[0], "y": g[1], "tolerance": max(1.0, cell)},
        "obstacles": [{"kind": "raster", "origin": [0.0, 0.0], "cell": cell, "rows": rows}],
        "sensing": {"mode": sensing, "sonar_range": 30.0},
        "simulation": {"dt": 0.01, "max_time": round(min(36000.0, 4.0 * (w + h) * cell), 1),
                       "seed": 0},
        "metadata": {"source": "MovingAI .map", "cell": cell},
    })


def import_map(path: str | Path, cell: float, **kw) -> Scenario:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{path}: cannot read: {exc}") from None
    return map_scenario(read_map(text), cell, path.stem, **kw)
