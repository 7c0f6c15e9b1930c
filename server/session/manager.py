"""All live sessions of the process: bounded in number and in memory, idle ones closed.

Memory: a session's cost is estimated from its world's grid and its runs
(`session_mb`: measured, server RSS with sessions open, on the bundled worlds: about
6.5 MB for a 201 x 201 world and 105 MB for archipelago-500m's 1,001 x 1,001, each run
holding its own fields); a new session, a world loaded into one, or more compare runs
that would take the sum past `memory_mb` (serve --live-memory-mb, half the machine's
memory by default) are refused with a message naming the option.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from planner.contract.scenario import Scenario
from server.session import world_edit as we
from server.session.session import Session, SessionLimits

BASE_MB = 4.0  # a session on an empty world (its runs, histories, the view's copies)
BYTES_PER_NODE_RUN = 100.0  # the fields and work arrays of one run, per grid node


class SessionLimitError(RuntimeError):
    """No room for another session."""


def session_mb(scenario: Scenario, runs: int = 1) -> float:
    """The estimated memory of a session on `scenario` with `runs` runs, MB."""
    nodes = we.grid_nodes(scenario)  # a 3D world: every layer's
    return BASE_MB + BYTES_PER_NODE_RUN * nodes * max(runs, 1) / 2**20


def default_memory_mb() -> float:
    """Half the machine's memory."""
    import psutil

    return psutil.virtual_memory().total / 2**20 / 2


class SessionManager:
    """All live sessions: bounded in number, idle ones closed by a reaper thread."""

    def __init__(self, default_scenario: Scenario | Callable[[], Scenario] | None = None, *,
                 max_sessions: int = 40, idle_timeout_s: float = 30 * 60,
                 limits: SessionLimits | None = None, memory_mb: float | None = None):
        self._default = default_scenario
        self.max_sessions = max_sessions
        self.memory_mb = default_memory_mb() if memory_mb is None else memory_mb
        self.idle_timeout_s = idle_timeout_s
        self.limits = limits or SessionLimits()
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._reaper: threading.Thread | None = None

    def _default_scenario(self) -> Scenario:
        d = self._default
        if d is None:
            from server.api.bundled import bundled

            return bundled("narrow-waterway")
        return d() if callable(d) else d

    def create(self, scenario: Scenario | None = None, trusted: bool = False) -> Session:
        """A new session on `scenario` (checked against the limits unless `trusted`) or
        on the default world (the operator's choice: never refused for its size)."""
        with self._lock:
            if len(self._sessions) >= self.max_sessions:
                raise SessionLimitError(
                    f"the server already runs {self.max_sessions} live sessions; "
                    "close a tab or try again later")
            if scenario is None:
                scenario, trusted = self._default_scenario(), True
            need = session_mb(scenario)
            if self.used_mb() + need > self.memory_mb:
                raise SessionLimitError(self._over(need, "another tab"))
            s = Session(scenario, self.limits, trusted=trusted)
            s.world.admit = lambda sc, s=s: self._admit(s, sc, len(s.runs.runs))
            s.runs.admit = lambda n, s=s: self._admit(s, s.world.scenario, n)
            self._sessions[s.id] = s
            return s

    def used_mb(self, but: Session | None = None) -> float:
        """The estimated memory of the open sessions (all but `but`), MB."""
        return sum(session_mb(s.world.scenario, len(s.runs.runs))
                   for s in list(self._sessions.values()) if s is not but)

    def _over(self, need: float, what: str) -> str:
        return (f"{what} would take the live sessions to about "
                f"{self.used_mb() + need:.0f} MB, past the server's budget of "
                f"{self.memory_mb:.0f} MB (serve --live-memory-mb); close a tab, use a "
                "coarser map.resolution or fewer compare planners")

    def _admit(self, s: Session, scenario: Scenario, runs: int) -> str | None:
        """Why `s` may not hold `scenario` with `runs` runs (None: it may)."""
        need = session_mb(scenario, runs)
        if need <= session_mb(s.world.scenario, len(s.runs.runs)):
            return None  # no larger than now
        if self.used_mb(but=s) + need > self.memory_mb:
            return self._over(need - session_mb(s.world.scenario, len(s.runs.runs)),
                              "this world")
        return None

    def get(self, session_id: str) -> Session:
        return self._sessions[session_id]

    def list(self) -> list[Session]:
        return list(self._sessions.values())

    def close(self, session_id: str) -> None:
        with self._lock:
            s = self._sessions.pop(session_id, None)
        if s is not None:
            s.close()

    def close_idle(self, now: float | None = None) -> list[str]:
        """Close sessions idle for longer than idle_timeout_s (playing counts as active)."""
        now = time.monotonic() if now is None else now
        stale = [s.id for s in self.list()
                 if not s.runs.playing and now - s.last_active > self.idle_timeout_s]
        for sid in stale:
            self.close(sid)
        return stale

    def start(self, interval_s: float = 30.0) -> None:
        def reap():
            while not self._stop.wait(interval_s):
                self.close_idle()

        self._reaper = threading.Thread(target=reap, name="session-reaper", daemon=True)
        self._reaper.start()

    def stop(self) -> None:
        self._stop.set()
        for sid in list(self._sessions):
            self.close(sid)
        if self._reaper is not None:
            self._reaper.join(timeout=2.0)
