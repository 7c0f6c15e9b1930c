"""How often each tab's map is sent, so that a full class degrades gracefully: the
simulations keep real time and every tab keeps a few updates a second, instead of the
server refusing tabs or the runs falling behind.

`RenderBudget.period()` is the wall time between two batches of one tab: the server's
`--fps` (12.5 by default) while few tabs are open; with many, the tabs share
`BATCHES_PER_S` batches a second (30 tabs: 5 each); and while a playing session falls
behind real time (a run thread waiting for the interpreter behind the render threads),
the period grows until it keeps up again, and shrinks back when it does.

`RenderBudget.field_period(floor)`: how often a tab's field image may be redrawn while
it changes (a moving obstacle's barrier moves each step): at most once in
`FIELD_BATCHES` batches, so that under load the vehicle, its trail and the sonar keep
more of the batches (the image is most of a batch's cost) and the field follows a
little later; one tab alone keeps its layer's own `floor` (0.25 s at 12.5 batches a
second).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

BATCHES_PER_S = 150.0  # over every tab of the server
LAG_S = 0.15  # a playing run this late (smoothed) backs the render loops off
MAX_PERIOD_S = 1.0
UPDATE_S = 0.5  # the back-off is re-decided this often
FIELD_BATCHES = 3  # a changing field image is redrawn at most once in this many batches


class RenderBudget:
    def __init__(self, live: Any, batches_per_s: float = BATCHES_PER_S,
                 clock: Callable[[], float] = time.monotonic):
        self.live = live
        self.clock = clock
        self.batches_per_s = batches_per_s
        self.backoff = 1.0
        self._t = 0.0
        self._lock = threading.Lock()

    def lag(self) -> float:
        """The largest smoothed lateness of a playing run at a real-time-ish speed, s."""
        mgr = getattr(self.live, "manager", None)
        sessions = mgr.list() if mgr is not None else []
        return max((s.runs.lag_s for s in sessions if s.runs.playing), default=0.0)

    def _update(self, now: float) -> None:
        with self._lock:
            if now - self._t < UPDATE_S:
                return
            self._t = now
            if self.lag() > LAG_S:
                self.backoff = min(self.backoff * 1.5, 20.0)
            else:
                self.backoff = max(self.backoff * 0.8, 1.0)

    def field_period(self, floor: float) -> float:
        """Seconds between two redraws of a tab's changing field image, at least."""
        return max(floor, FIELD_BATCHES * self.period())

    def period(self) -> float:
        now = self.clock()
        if now - self._t >= UPDATE_S:
            self._update(now)
        n = max(1, len(self.live.views))
        base = max(1.0 / self.live.fps, n / self.batches_per_s)
        return min(base * self.backoff, MAX_PERIOD_S)
