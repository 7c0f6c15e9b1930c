"""The tab's notifications: a run's end (goal reached, collision, time up, planner
failed), refused edits and errors, with obstacles named as on the map. A run's end
stays until closed, or until the runs start over (Reset, a new world, compare planners,
a change of planner): then it no longer says anything of what is on the map."""

from __future__ import annotations

import re
from typing import Any

# The view (server/live/view.py) owns the notices, so it is typed here by name only.
ClientView = Any

EVENT_TITLES = {"reached": "Goal reached", "collided": "Collision", "timeout": "Time up",
                "error": "Planner failed"}
EVENT_COLOURS = {"reached": "green", "collided": "red"}


class Notices:
    def __init__(self, view: ClientView):
        self.view = view
        self._run_notes: list[Any] = []  # the runs' ends shown, dismissed when they restart
        self._run_version: int | None = None
        view.session.runs.subscribe(self._on_session_event)

    def name_obstacles(self, text: str) -> str:
        """`obstacles[3]` in a message followed by what and where it is, as on the map."""
        s = self.view.session
        return re.sub(r"obstacles\[(\d+)\]", lambda m: f"{m.group(0)} (#{m.group(1)}, "
                      f"{s.world.describe_obstacle(int(m.group(1)))})", text, count=3)

    def notify(self, title: str, body: str, color: str = "blue",
               auto_close: float | None = 6.0) -> Any | None:
        try:
            return self.view.client.add_notification(title, body, color=color,
                                                     auto_close_seconds=auto_close)
        except Exception:
            return None

    def _on_session_event(self, event: str) -> None:
        if event == "infeasible":
            return  # shown in the readouts; a notification per step would flood the page
        note = self.notify(EVENT_TITLES.get(event, event), self.view.session.frame().message,
                           EVENT_COLOURS.get(event, "orange"), auto_close=None)
        if note is not None:
            self._run_notes.append(note)

    def update(self, run_version: int) -> None:
        """Every render tick: the runs started over since the last one: their ends go."""
        if run_version != self._run_version:
            self._run_version = run_version
            notes, self._run_notes = self._run_notes, []
            for note in notes:
                try:
                    note.remove()
                except Exception:  # closed by the user already
                    pass
