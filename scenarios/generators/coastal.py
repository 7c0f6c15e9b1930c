"""Generate the bundled "coastal" scenario (``scenarios/coastal.json``) at the paper's scale.

The map is real coastline: the GSHHG full-resolution shorelines (roaring-landmask,
through ``planner.worlds.coast``, the code behind ``auv-sandbox import-coast``) in the
box 121.8-122.2 E, 29.6-30.0 N, the south-west of the Zhoushan archipelago off Ningbo
(Zhejiang, China): the Beilun coast and the Xiangshan peninsula in the west, Meishan,
Liuheng and the islands around them in the east. The box is scaled to a 100 m x 100 m
map (about 2.6 m per km east-west, 2.2 m per km north-south), land as 1 m raster
cells, the fields on a 0.5 m grid, global sensing (the paper's "global motion planning"
on "a scaled-down replica of a real coastal map").

The paper's route is 191 m (A* and FMM) and its MPC-FMCBF keeps 1.86 m from the coast,
which needs passages of at least 3.7 m. At the wider extent first proposed (121.5-122.9
E, 29.3-30.7 N) no water route between points 3 m from land is longer than about
140 m, so no such route exists there; ``--search`` scans a box for start/goal pairs whose
shortest water route is 150-230 m and whose route keeping 1.85 m from land is at most
3 % (+1 m) longer, i.e. the shortest route needs no passage narrower than 3.7 m. START
and GOAL below came from such a scan (on a 2 m lattice, over 98 boxes of 0.3 and 0.4
degrees over the archipelago; this box gave the route nearest 191 m): from the channel
north of the Beilun coast (north-west) round the east of the peninsula into Xiangshan
Bay (south-west).

The script builds the scenario, then checks and asserts, with the project's own
planners on the file it writes, what the README promises:

* A*'s route (``astar``) is 150-230 m long;
* every passage on it is at least 3.7 m wide (land-to-land width perpendicular to the
  route, measured every 0.2 m against the land cells);
* MPC-FMCBF (defaults) reaches the goal with no collision, at least 1.0 m from land,
  on a path within 10 % of A*'s.

Run with the project installed and its ``coast`` extra (``pip install -e '.[coast]'``)::

    python scenarios/generators/coastal.py [--out PATH] [--search]

The output is deterministic: re-running regenerates exactly the same file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from planner.contract.scenario import Scenario, save_scenario
from planner.sim.simulation import run
from planner.worlds.coast import BBox, import_coast, land_cells, landmask

BOX = BBox(121.8, 29.6, 122.2, 30.0)
SIZE = 100.0  # m, square map
CELL = 1.0  # m per land raster cell
RESOLUTION = 0.5  # m, field grid
START = (6.0, 92.0)  # the channel north of the Beilun coast
GOAL = (2.0, 12.0)  # Xiangshan Bay
MIN_PASSAGE = 3.7  # m: what the paper's 1.86 m clearance needs
ROUTE_RANGE = (150.0, 230.0)  # m: A*'s route, the paper's is 191 m
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "coastal.json"


def build() -> Scenario:
    sc = import_coast(BOX, size=SIZE, resolution=RESOLUTION, start=START, goal=GOAL,
                      sensing="global", cell=CELL, name="coastal", progress=print)
    km_x, km_y = BOX.extent_km()
    return sc.with_changes(
        description=(
            "South-west of the Zhoushan archipelago off Ningbo (Zhejiang, China), "
            f"{BOX.label()} ({km_x:.1f} x {km_y:.1f} km), from the GSHHG full-resolution "
            "shorelines scaled to 100 m x 100 m: from the channel north of the Beilun coast "
            "round the east of the Xiangshan peninsula into Xiangshan Bay. The whole map is "
            "known in advance (global sensing)."),
        metadata={**sc.metadata, "generator": "scenarios/generators/coastal.py"})


def passage_widths(land: np.ndarray, path: np.ndarray, cell: float,
                   reach: float = 30.0, step: float = 0.02) -> np.ndarray:
    """Land-to-land width (m) perpendicular to the polyline `path` (n, 2) at its inner
    vertices; a side that meets the map's edge or nothing within `reach` counts as open."""
    n = land.shape[0]
    tangent = path[2:] - path[:-2]
    norm = np.hypot(*tangent.T)
    ok = norm > 0
    normal = np.column_stack([-tangent[ok, 1], tangent[ok, 0]]) / norm[ok, None]
    pts = path[1:-1][ok]
    s = np.arange(0.0, reach, step)
    widths = np.zeros(len(pts))
    for sign in (1.0, -1.0):
        ray = pts[:, None, :] + sign * s[None, :, None] * normal[:, None, :]
        j = np.floor(ray[..., 0] / cell).astype(int)
        i = n - 1 - np.floor(ray[..., 1] / cell).astype(int)
        inside = (j >= 0) & (j < n) & (i >= 0) & (i < n)
        hit = np.zeros(inside.shape, bool)
        hit[inside] = land[i[inside], j[inside]]
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        widths += np.where(first >= 0, s[np.maximum(first, 0)], np.inf)
    return widths


def check(sc: Scenario) -> None:
    """Assert the promises of the module docstring; print the figures."""
    land = np.array([[c == "#" for c in r] for r in sc.obstacles[0].rows])
    astar = run(sc, "astar")
    a = astar.metrics
    path = np.column_stack([astar.trajectory.x, astar.trajectory.y])
    widths = passage_widths(land, path, sc.obstacles[0].cell)
    k = int(np.argmin(widths))
    print(f"A*: reached {a.reached}, route {a.path_length:.1f} m, clearance "
          f"{a.min_clearance:.2f} m; narrowest passage on it {widths[k]:.2f} m near "
          f"({path[k + 1, 0]:.1f}, {path[k + 1, 1]:.1f})")
    assert a.reached and ROUTE_RANGE[0] <= a.path_length <= ROUTE_RANGE[1], a
    assert widths[k] >= MIN_PASSAGE, f"a passage of {widths[k]:.2f} m on A*'s route"
    m = run(sc, "mpc-fmcbf").metrics
    print(f"MPC-FMCBF: reached {m.reached}, collided {m.collided}, clearance "
          f"{m.min_clearance:.3f} m, path {m.path_length:.1f} m "
          f"({100 * (m.path_length / a.path_length - 1):+.1f} % against A*), "
          f"{m.travel_time:.1f} s")
    assert m.reached and not m.collided and m.min_clearance >= 1.0, m
    assert m.path_length <= 1.1 * a.path_length, m


def search(box: BBox, spacing: float = 3.0, goals: int = 60) -> None:
    """Print start/goal pairs of `box` as described in the module docstring."""
    import skfmm
    from scipy import ndimage

    n = round(SIZE / CELL)
    land = land_cells(landmask(print), box, n)[::-1]  # row 0 south
    side = round(SIZE / RESOLUTION) + 1
    y, x = np.indices((side, side)) * RESOLUTION  # grid nodes, both borders included
    occ = np.zeros((side, side), bool)
    for ey in (-1e-6, 1e-6):  # a node on a cell's edge or corner touches every cell there
        for ex in (-1e-6, 1e-6):
            i = np.clip(np.floor((y + ey) / CELL).astype(int), 0, n - 1)
            j = np.clip(np.floor((x + ex) / CELL).astype(int), 0, n - 1)
            occ |= land[i, j]
    clear = ndimage.distance_transform_edt(~occ) * RESOLUTION

    def route(blocked: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
        phi = np.ones(blocked.shape)
        phi[seed] = -1.0
        d = skfmm.distance(np.ma.MaskedArray(phi, blocked), dx=RESOLUTION)
        return np.ma.filled(np.ma.MaskedArray(d), np.inf)

    every = round(spacing / RESOLUTION)
    cand = np.argwhere(clear >= 2.5)
    cand = cand[(cand[:, 0] % every == 0) & (cand[:, 1] % every == 0)]
    rng = np.random.default_rng(0)
    found = []
    for g in cand[rng.choice(len(cand), min(goals, len(cand)), replace=False)]:
        free = route(occ, tuple(g))[cand[:, 0], cand[:, 1]]
        safe = route(clear < MIN_PASSAGE / 2, tuple(g))[cand[:, 0], cand[:, 1]]
        ok = (free >= ROUTE_RANGE[0]) & (free <= ROUTE_RANGE[1]) & (safe <= 1.03 * free + 1)
        for c in np.nonzero(ok)[0]:
            xy = lambda ij: (float(ij[1] * RESOLUTION), float(ij[0] * RESOLUTION))  # noqa: E731
            found.append((abs(free[c] - 191.0), xy(cand[c]), xy(g), free[c], safe[c]))
    for f in sorted(found)[:20]:
        print(f"start {f[1]}, goal {f[2]}: water route {f[3]:.1f} m, keeping "
              f"{MIN_PASSAGE / 2} m from land {f[4]:.1f} m")
    if not found:
        print("no pair found in", box.label())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output JSON path")
    parser.add_argument("--search", metavar="W,S,E,N", nargs="?", const=",".join(
        str(v) for v in (BOX.west, BOX.south, BOX.east, BOX.north)),
        help="print candidate start/goal pairs of a box (default: BOX) instead")
    args = parser.parse_args()
    if args.search:
        search(BBox.parse(args.search))
        return
    sc = build()
    check(sc)
    save_scenario(sc, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
