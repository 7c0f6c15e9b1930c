"""Classes: a teacher's session, the student sessions that joined it by a short code, and
the board of their finished runs. No web here (server/api/routes/classes.py serves the
board over REST, server/live/classroom.py the teacher's and students' panels).

A `Class` has a short `code` (what students type or get in a link), a teacher `key`
(only its holder presents and sends worlds), the presenter's session, the world last sent
to the class, its students (session -> name) and its `runs`: one row per finished run of
a student (who, planner, the parameters changed from the planner's defaults, status,
clearance, travel time), newest last, bounded. `Classroom` holds every class of the
server, bounded in number; all of it is thread-safe.
"""

from __future__ import annotations

import math
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from planner.contract.scenario import Scenario
from planner.planners.base import planner_class
from server.session.live_run import Run
from server.session.session import Session

CODE_ALPHABET = "ABCDEFGHJKMNPQRSTUVWXYZ23456789"  # no 0/O, 1/I/L: read off a projector
CODE_LENGTH = 5
MAX_CLASSES = 64
MAX_RUNS = 5000  # rows kept per class board; older ones are dropped
MAX_NAME = 40
ROW_FIELDS = ("seq", "student", "planner", "params", "status", "min_clearance",
              "travel_time", "path_length", "world", "edited", "finished_at")


class ClassError(LookupError):
    """An unknown class code, a wrong teacher key, or no room for another class."""


def clean_name(name: str | None, fallback: str) -> str:
    """A student's display name: printable, trimmed, at most MAX_NAME characters."""
    text = "".join(ch for ch in (name or "") if ch.isprintable()).strip()
    return text[:MAX_NAME] or fallback


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def changed_params(run: Run) -> dict[str, Any]:
    """The run's planner parameters that differ from that planner's defaults."""
    p = getattr(run.sim.planner, "params", None)
    if p is None:
        return {}
    try:
        defaults = vars(planner_class(run.planner).Params())
    except Exception:
        return {}
    return {k: v for k, v in vars(p).items() if k in defaults and defaults[k] != v}


@dataclass
class Class:
    code: str
    key: str
    presenter: str | None = None  # the teacher's session id
    world: Scenario | None = None  # the world last sent to the class
    world_version: int = 0
    students: dict[str, tuple[str, Session]] = field(default_factory=dict)
    runs: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=MAX_RUNS))
    seq: int = 0
    created: float = field(default_factory=time.time)


class Classroom:
    """Every class of the server."""

    def __init__(self, max_classes: int = MAX_CLASSES):
        self.max_classes = max_classes
        self._classes: dict[str, Class] = {}
        self._lock = threading.Lock()

    # -- classes --------------------------------------------------------------------------
    def create(self, presenter: str | None = None) -> Class:
        """A new class with a fresh code and teacher key, presented by that session."""
        with self._lock:
            if len(self._classes) >= self.max_classes:
                raise ClassError(f"the server already holds {self.max_classes} classes")
            while True:
                code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))
                if code not in self._classes:
                    break
            c = Class(code, secrets.token_urlsafe(12), presenter)
            self._classes[code] = c
            return c

    def get(self, code: str) -> Class:
        c = self._classes.get((code or "").strip().upper())
        if c is None:
            raise ClassError(f"class: no class '{code[:20]}' on this server (codes are "
                             f"{CODE_LENGTH} letters and digits, as the teacher's link "
                             "shows)")
        return c

    def teacher(self, code: str, key: str) -> Class:
        """The class, if `key` is its teacher key."""
        c = self.get(code)
        if not secrets.compare_digest(key or "", c.key):
            raise ClassError("class: this link does not carry the class's teacher key")
        return c

    def present(self, code: str, key: str, session_id: str) -> Class:
        """The teacher's (new) tab becomes the class's presenter."""
        c = self.teacher(code, key)
        with self._lock:
            c.presenter = session_id
        return c

    def list(self) -> list[Class]:
        return list(self._classes.values())

    # -- students -------------------------------------------------------------------------
    def join(self, code: str, session: Session, name: str | None,
             load_world: bool = True) -> Class:
        """`session` joins the class as `name`: it gets the class's world (if one was
        sent and `load_world`) and each of its runs that ends is written on the board."""
        c = self.get(code)
        with self._lock:
            label = clean_name(name, f"student {len(c.students) + 1}")
            c.students[session.id] = (label, session)
            world = c.world
        if world is not None and load_world:
            session.world.load(world, trusted=True)
        session.runs.on_run_end(lambda i, run: self._record(c, session, run))
        return c

    def leave(self, session_id: str) -> None:
        """A session closed: it leaves every class (its runs stay on the boards)."""
        with self._lock:
            for c in self._classes.values():
                c.students.pop(session_id, None)
                if c.presenter == session_id:
                    c.presenter = None

    def send_world(self, code: str, key: str, scenario: Scenario) -> int:
        """The teacher's world into every student tab of the class (each restarts on it,
        paused, as after a load; undoable there) and for students who join later.
        Returns how many tabs got it."""
        c = self.teacher(code, key)
        with self._lock:
            c.world, c.world_version = scenario, c.world_version + 1
            sessions = [s for _, s in c.students.values()]
        n = 0
        for s in sessions:
            if not s.closed:
                s.world.load(scenario, trusted=True)
                n += 1
        return n

    # -- the board ------------------------------------------------------------------------
    def _record(self, c: Class, session: Session, run: Run) -> None:
        row = run.table_row()
        with self._lock:
            name = c.students.get(session.id, (session.id, None))[0]
            c.seq += 1
            c.runs.append({
                "seq": c.seq, "student": name, "planner": run.planner,
                "params": changed_params(run), "status": run.status,
                "min_clearance": _finite(row.get("min_clearance")),
                "travel_time": _finite(row.get("travel_time", row.get("t"))),
                "path_length": _finite(row.get("path_length")),
                "world": session.world.scenario.name, "edited": bool(row.get("edited")),
                "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            })

    def runs(self, code: str, since: int = 0) -> list[dict[str, Any]]:
        """The board's rows with `seq` > `since`, oldest first."""
        c = self.get(code)
        with self._lock:
            return [dict(r) for r in c.runs if r["seq"] > since]

    def summary(self, code: str) -> dict[str, Any]:
        c = self.get(code)
        with self._lock:
            return {"code": c.code, "students": sorted(n for n, _ in c.students.values()),
                    "presenting": c.presenter is not None, "runs": len(c.runs),
                    "last_seq": c.seq, "world": c.world.name if c.world else None,
                    "world_version": c.world_version}
