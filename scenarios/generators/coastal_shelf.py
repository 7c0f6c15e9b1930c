"""Generate the bundled 3D "coastal-shelf" scenario (``scenarios/coastal-shelf.json``).

The coast of the bundled 2D "coastal" world (GSHHG full-resolution shorelines in the box
121.8-122.2 E, 29.6-30.0 N, the south-west of the Zhoushan archipelago, scaled to a
100 m x 100 m map) made with ``auv-sandbox import-coast --depth``: the seabed deepens
from the shore on the shelf model of planner/worlds/coast_depth.py (2 m of water at the
shoreline, 0.5 m deeper per metre offshore, at most 12 m: the map's bottom), land as a
full-height raster of 2 m cells (the importer's default, twice the field grid), the
fields on 1 m cells and 1 m layers (docs/depth.md says why), local sensing. Start and
goal are picked by the importer (3 m from land, the longest clear route: along the south
coast, about 99 m), each halfway down its water column. The same file comes from the command line::

    auv-sandbox import-coast --bbox 121.8,29.6,122.2,30.0 --resolution 1 --depth 12 \\
        --clearance 3 --name coastal-shelf --out scenarios/coastal-shelf.json

The script writes it, then checks with the project's planner on the file it wrote that
MPC-FMCBF (defaults) reaches the goal without collision. Needs the ``coast`` extra
(``pip install -e '.[coast]'``)::

    python scenarios/generators/coastal_shelf.py [--out PATH]

The output is deterministic: re-running regenerates exactly the same file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.contract.scenario import save_scenario
from planner.sim.simulation3d import make_simulation
from planner.worlds.coast import BBox, import_coast
from planner.worlds.coast_depth import ShelfDepth

BOX = BBox(121.8, 29.6, 122.2, 30.0)
DEPTH = ShelfDepth(bottom=12.0, resolution=1.0, shore_depth=2.0, slope=0.5)
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "coastal-shelf.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args()
    sc = import_coast(BOX, size=100.0, resolution=1.0, sensing="local", name="coastal-shelf",
                      clearance=3.0, depth=DEPTH)
    save_scenario(sc, args.out)
    m = make_simulation(sc).run().metrics
    print(f"wrote {args.out}: start ({sc.start.x:g}, {sc.start.y:g}, {sc.start.z:g}), goal "
          f"({sc.goal.x:g}, {sc.goal.y:g}, {sc.goal.z:g}); MPC-FMCBF {m.status} in "
          f"{m.travel_time} s, clearance {m.min_clearance} m")
    assert m.reached and not m.collided, m


if __name__ == "__main__":
    main()
