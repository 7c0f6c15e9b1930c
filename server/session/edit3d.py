"""The edits of a 3D world's heights, as pure `Scenario -> Scenario` functions (the 3D
view's: an obstacle's vertical extent, the start's and the goal's depth). The
footprints are edited as in 2D (server/session/world_edit.py). ScenarioError names the
field.
"""

from __future__ import annotations

from planner.contract.scenario import Scenario, ScenarioError
from server.session import world_edit as we


def _need_3d(sc: Scenario, what: str) -> None:
    if not sc.is_3d:
        raise ScenarioError([f"{what}: a height needs a 3D world (map.depth)"])


def set_height(sc: Scenario, index: int, z_min: float | None, z_max: float | None
               ) -> Scenario:
    """obstacles[index] between z_min and z_max (m, up positive); None, a z_min at or
    below the grid's bottom or a z_max at or above the surface: no bound there (it
    reaches the seabed, the surface), as the file format reads a missing one."""
    _need_3d(sc, f"obstacles[{index}]")
    d = sc.map.depth
    if not 0 <= index < len(sc.obstacles):
        raise ScenarioError([f"obstacles[{index}]: no such obstacle"])
    lo = None if z_min is None or z_min <= d.bottom else float(z_min)
    hi = None if z_max is None or z_max >= d.top else float(z_max)
    if lo is not None and hi is not None and lo >= hi:
        raise ScenarioError([f"obstacles[{index}].z_min: {lo:g} m is not below z_max "
                             f"({hi:g} m)"])
    obs = we.obstacles(sc)
    o = obs[index]
    o.pop("z_min", None)
    o.pop("z_max", None)
    if lo is not None:
        o["z_min"] = lo
    if hi is not None:
        o["z_max"] = hi
    return we.edit(sc, obstacles=obs)


def set_depths(sc: Scenario, start_z: float, goal_z: float) -> Scenario:
    """The start's and the goal's heights (m, up positive: -10 is 10 m down)."""
    _need_3d(sc, "start.z")
    start = sc.start.model_dump(mode="json", exclude_none=True)
    goal = sc.goal.model_dump(mode="json", exclude_none=True)
    start["z"], goal["z"] = float(start_z), float(goal_z)
    return we.edit(sc, start=start, goal=goal)
