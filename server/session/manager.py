"""All live sessions of the process: bounded in number, idle ones closed."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from planner.contract.scenario import Scenario
from server.session.session import Session, SessionLimits


class SessionLimitError(RuntimeError):
    """No room for another session."""


class SessionManager:
    """All live sessions: bounded in number, idle ones closed by a reaper thread."""

    def __init__(self, default_scenario: Scenario | Callable[[], Scenario] | None = None, *,
                 max_sessions: int = 16, idle_timeout_s: float = 30 * 60,
                 limits: SessionLimits | None = None):
        self._default = default_scenario
        self.max_sessions = max_sessions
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
            s = Session(scenario, self.limits, trusted=trusted)
            self._sessions[s.id] = s
            return s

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
