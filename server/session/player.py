"""Pacing of a playing session: when the next planner step is due.

A `Player` holds whether the session plays and at what speed (simulated seconds per wall
second; `math.inf` runs as fast as it goes, clamped to `max_speed`). It keeps an anchor
(wall time, simulated time) set when play starts or the speed changes, so the simulated
clock follows the wall clock without drift. Not thread-safe: the session's lock guards it.
"""

from __future__ import annotations

import math


class Player:
    def __init__(self, max_speed: float = 200.0):
        self.max_speed = max_speed
        self.playing = False
        self.speed = 1.0
        self._anchor: tuple[float, float] | None = None

    def play(self) -> None:
        self.playing = True
        self._anchor = None

    def pause(self) -> None:
        self.playing = False

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError("speed: must be > 0")
        self.speed = min(float(speed), self.max_speed)
        self._anchor = None

    def rewind(self) -> None:
        """The simulated clock jumped (new runs): re-anchor at the next step."""
        self._anchor = None

    def wait_s(self, t_sim: float, now: float) -> float:
        """Wall seconds until the step at simulated time `t_sim` is due (<= 0: now)."""
        if self._anchor is None:
            self._anchor = (now, t_sim)
        return self._due_in(t_sim, now)

    def _due_in(self, t_sim: float, now: float) -> float:
        wall0, t0 = self._anchor
        return (t_sim - t0) / self.speed - (now - wall0)

    def behind_s(self, t_sim: float, now: float) -> float | None:
        """How many wall seconds the step at simulated time `t_sim` is overdue (0 while the
        simulation keeps its speed); None unless playing at a real-time-ish speed since an
        anchor (the first step after Play or a change of speed)."""
        if not self.smooth or self._anchor is None:
            return None
        return max(0.0, -self._due_in(t_sim, now))

    @property
    def smooth(self) -> bool:
        """Whether drawn poses may be extrapolated between steps (real-time-ish speeds)."""
        return self.playing and math.isfinite(self.speed) and self.speed < self.max_speed
