"""The world of one live session and the intents that edit it, with an undo history.

A `WorldEditor` holds the session's world (a `Scenario`), its version counter and the undo
`History`; every edit is a pure function of `server.session.world_edit` applied here under
the session's lock, checked against the session's limits first (a refused edit leaves the
world as it was). After each change it tells its listener (the session's `RunSet`) so the
runs go on in the new world. No runs, no threads of its own, no web.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from planner.contract.scenario import (
    Scenario,
    ScenarioError,
    dumps_scenario,
    loads_scenario,
)
from server.session import world_edit as we

WorldListener = Callable[[Scenario, bool], None]
"""`listener(world, loaded)`: the world changed; `loaded`: a whole world was loaded, so the
runs start again from it (paused) with its planner and parameters."""


class WorldEditor:
    """The session's world, edited by the pure functions of world_edit (undoable)."""

    def __init__(self, scenario: Scenario, limits: we.WorldLimits, lock: threading.RLock,
                 touch: Callable[[], None] = lambda: None, trusted: bool = False):
        self.limits = limits
        self._lock = lock
        self._touch = touch
        errs = we.cost_errors(scenario, limits, grid=not trusted)
        if errs:
            raise ScenarioError(errs)
        self.scenario = scenario
        self.version = 0
        self._history = we.History()
        self.listener: WorldListener | None = None

    # -- applying a world -----------------------------------------------------------------
    def apply(self, scenario: Scenario, undoable: bool = True, loaded: bool = False,
              trusted: bool = False) -> None:
        """Make `scenario` the world, checked against the limits first: its obstacles
        always; its grid unless `trusted` (a bundled world, one this session had) or, for
        an edit (not a load), no larger than the current one (a world already accepted)."""
        with self._lock:
            grew = we.grid_nodes(scenario) > we.grid_nodes(self.scenario)
            errs = we.cost_errors(scenario, self.limits,
                                  grid=not trusted and (grew or loaded))
            if errs:
                raise ScenarioError(errs)
            self._touch()
            if undoable:
                self._history.push(self.scenario)
            self.scenario = scenario
            self.version += 1
            if self.listener is not None:
                self.listener(scenario, loaded)

    def set_planner_entry(self, name: str, params: dict[str, Any]) -> None:
        """The file's `planner` entry follows the main planner (not an edit of the world:
        no version bump, no undo step)."""
        with self._lock:
            self.scenario = we.set_planner(self.scenario, name, params)

    def edit(self, fn: Callable[..., Scenario | None], *args: Any, **kw: Any) -> bool:
        """Apply the pure edit `fn(world, ...)`; False when it changed nothing."""
        with self._lock:
            sc = fn(self.scenario, *args, **kw)  # ScenarioError names the field
            if sc is None:
                return False
            self.apply(sc)
            return True

    def undo(self) -> bool:
        """Undo the last edit of the world; False when there is nothing to undo."""
        with self._lock:
            prev = self._history.pop()
            if prev is None:
                return False
            self.apply(prev, undoable=False, trusted=True)
            return True

    @property
    def can_undo(self) -> bool:
        return bool(self._history)

    # -- whole worlds ---------------------------------------------------------------------
    def load(self, scenario: Scenario, trusted: bool = False) -> None:
        """Replace the world (undoable); the runs restart from its start, paused, with its
        planner and parameters. `trusted`: a world whose cost the server accepts whatever
        the limits (bundled, or the operator's `serve --scenario`)."""
        self.apply(scenario, loaded=True, trusted=trusted)

    def load_bundled(self, name: str) -> None:
        """Replace the world by a bundled scenario, by name only (never a path)."""
        from server.api.bundled import UnknownScenario, bundled

        try:
            scenario = bundled(name)
        except UnknownScenario as exc:
            raise ScenarioError([f"scenario: {exc}"]) from None
        self.load(scenario, trusted=True)

    def load_text(self, text: str | bytes) -> Scenario:
        """Load an uploaded file; raises ScenarioError (world kept) when it is invalid."""
        cap = getattr(self.limits, "max_upload_bytes", None)
        if cap is not None and len(text) > cap:
            raise ScenarioError([f"(file): larger than {cap} bytes (AUV_MAX_REQUEST_BYTES)"])
        if isinstance(text, bytes):
            try:
                text = text.decode("utf-8")
            except UnicodeDecodeError:
                raise ScenarioError(["(file): not UTF-8 text"]) from None
        sc = loads_scenario(text)
        self.load(sc)
        return sc

    def import_coast(self, bbox: str, size: float,
                     progress: Callable[[str], None] | None = None) -> Scenario:
        """Load the real coast in `bbox` as a `size` m square world (world_edit.coast)."""
        sc = we.coast(bbox, size, progress)
        self.load(sc)
        return sc

    def new_world(self, width: float = 100.0, height: float = 100.0,
                  resolution: float = 0.5) -> None:
        self.load(we.blank(width, height, resolution))

    def dumps(self) -> str:
        """The current world in the file contract's format."""
        with self._lock:
            return dumps_scenario(self.scenario)

    # -- the edits ------------------------------------------------------------------------
    def add_obstacle(self, obstacle: dict[str, Any]) -> int:
        """Append an obstacle (contract form); returns its index."""
        with self._lock:
            n = len(self.scenario.obstacles)
            if n + 1 > self.limits.max_obstacles:
                raise ScenarioError([f"obstacles: more than {self.limits.max_obstacles} "
                                     "(AUV_MAX_OBSTACLES)"])
            self.edit(we.add_obstacle, obstacle)
            return n

    def remove_obstacle(self, index: int) -> None:
        self.edit(we.remove_obstacle, index)

    def move_obstacle(self, index: int, dx: float, dy: float) -> None:
        self.edit(we.move_obstacle, index, dx, dy)

    def set_velocity(self, index: int, vx: float, vy: float) -> None:
        self.edit(we.set_velocity, index, vx, vy)

    def set_start(self, x: float, y: float, heading: float | None = None) -> None:
        self.edit(we.set_start, x, y, heading)

    def set_goal(self, x: float, y: float, tolerance: float | None = None) -> None:
        self.edit(we.set_goal, x, y, tolerance)

    def set_sensing(self, mode: str | None = None, sonar_range: float | None = None) -> None:
        self.edit(we.set_sensing, mode, sonar_range)

    def paint(self, points: list[tuple[float, float]], radius: float,
              erase: bool = False) -> bool:
        """Brush (or erase) raster cells near a stroke; one stroke is one undoable edit."""
        return self.edit(we.paint, points, radius, erase)

    def describe_obstacle(self, index: int) -> str:
        with self._lock:
            return we.describe(self.scenario, index)
