"""What a connecting tab is, read from its websocket's path, and the view it gets.

The landing page opens viser's page with `?websocket=ws://HOST:PORT/PATH`, PATH saying
the tab's role (server/live/links.py):

- `/`                        its own session on the default world;
- `/fork/TOKEN`              its own session on a copy of a shared world (a share link);
- `/follow/SESSION`          a read-only view of another tab's session (a follow link);
- `/follow/class/CODE`       a read-only view of a class's presenter;
- `/class/CODE?name=NAME`    its own session, joined to a class (a student);
- `/teach/CODE?key=KEY`      its own session, presenting a class (the teacher, again).

A role that cannot be honoured (an unknown link or class, a full server, a world that
fails to open) is said on the page, never only in the log.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

from planner.contract.scenario import ScenarioError
from server.live.links import handshake
from server.session.classroom import ClassError
from server.session.manager import SessionLimitError
from server.session.shares import ShareError

log = logging.getLogger("server.live")


@dataclass(frozen=True)
class Role:
    kind: str  # own, fork, follow, follow-class, class, teach
    arg: str = ""  # the token, session id or class code
    name: str = ""  # a student's name
    key: str = ""  # a teacher's key


def parse(path: str | None) -> Role:
    """The role a websocket path asks for (an unknown path: an own tab)."""
    u = urlsplit(path or "/")
    parts = [p for p in u.path.split("/") if p]
    q = {k: v[0] for k, v in parse_qs(u.query).items() if v}
    if len(parts) == 2 and parts[0] == "fork":
        return Role("fork", parts[1])
    if len(parts) == 2 and parts[0] == "follow":
        return Role("follow", parts[1])
    if len(parts) == 3 and parts[:2] == ["follow", "class"]:
        return Role("follow-class", parts[2])
    if len(parts) == 2 and parts[0] == "class":
        return Role("class", parts[1], name=q.get("name", ""))
    if len(parts) == 2 and parts[0] == "teach":
        return Role("teach", parts[1], key=q.get("key", ""))
    return Role("own")


def refuse(client: Any, title: str, text: str) -> None:
    """Say on the tab's page why it got no live view."""
    try:
        client.gui.add_markdown(f"**{title}** {text}\n\n[Open your own sandbox](/)")
    except Exception:
        pass


def connect(live: Any, client: Any, view_cls: type) -> None:
    """Give a newly connected tab its view (`live`: the LiveServer, `view_cls`: the
    ClientView class)."""
    role = parse(getattr(handshake(live.server, client.client_id), "path", "/"))
    try:
        if role.kind in ("follow", "follow-class"):
            from server.live.follow import attach

            attach(live, client, role)
            return
        _own(live, client, view_cls, role)
    except SessionLimitError as exc:
        refuse(client, "The sandbox is full.", str(exc))
    except (ScenarioError, ShareError, ClassError) as exc:
        errors = getattr(exc, "errors", None) or [str(exc)]
        refuse(client, "This world could not be opened.",
               "\n".join(f"- `{e}`" for e in errors[:12]))
    except Exception as exc:  # said on the page, and logged with its traceback
        log.exception("a live tab failed to open")
        refuse(client, "The live view failed to open.", f"`{type(exc).__name__}: {exc}`")


def _own(live: Any, client: Any, view_cls: type, role: Role) -> None:
    room, scenario = live.classroom, None
    if role.kind == "fork":
        scenario = live.shares.get(role.arg)
    elif role.kind == "class":
        scenario = room.get(role.arg).world  # None: the default world until one is sent
    elif role.kind == "teach":
        room.teacher(role.arg, role.key)  # a wrong key refuses before a session exists
    session = live.manager.create(scenario, trusted=scenario is not None)
    try:
        if role.kind == "class":
            room.join(role.arg, session, role.name, load_world=False)
        elif role.kind == "teach":
            room.present(role.arg, role.key, session.id)
        view = view_cls(live, client, session)
    except BaseException:
        live.manager.close(session.id)
        room.leave(session.id)
        raise
    view.role = role
    live.views[client.client_id] = view
    from server.live.classroom import attach as class_panel

    class_panel(view)
    text = live.warmup.text() if getattr(live, "warmup", None) is not None else None
    if text:  # a fresh machine: the kernels still compile, the reference runs meanwhile
        view.notices.notify("Preparing the fast kernels", text, "yellow", auto_close=20.0)


def disconnect(live: Any, client: Any) -> None:
    view = live.views.pop(client.client_id, None)
    if view is None:
        return
    view.close()
    session = getattr(view, "session", None)
    if session is not None and getattr(view, "owns_session", True):
        live.classroom.leave(session.id)
        live.manager.close(session.id)
