"""The Share tab of a tab's panel: share and follow links, and the class (start one,
its code and links, "Send this world to the class"; for a student, the class joined).

Links point at the landing page (the API's port) as the other machines reach it
(server/live/links.py): `?share=TOKEN` opens a copy of this world, `?follow=SESSION` a
read-only view of this tab, `?class=CODE` joins the class (the page asks the student's
name), `?class=CODE&follow` watches the class's presenter, `/class/CODE` is the board,
`?teach=CODE&key=KEY` reopens the teacher's tab (keep that one to yourself).
"""

from __future__ import annotations

from typing import Any

import viser

from server.live.links import handshake, landing_base
from server.session.classroom import ClassError

# The view (server/live/view.py) owns this, so it is typed here by name only.
ClientView = Any


def _link(url: str) -> str:
    return f"[{url}]({url})"


class ShareControls:
    """Built inside the panel's Share tab; `attach(view)` fits it to the tab's role."""

    def __init__(self, view: ClientView):
        self.view = view
        gui = view.client.gui
        self.code: str | None = None
        self.key: str | None = None
        gui.add_markdown("Links open on any machine that reaches this server. A share "
                         "link gives its recipient their own copy of this world; a follow "
                         "link a read-only view of this tab, live.")
        self.share_btn = gui.add_button("Share link (a copy of this world)",
                                        icon=viser.Icon.SHARE)
        self.follow_btn = gui.add_button("Follow link (watch this tab)",
                                         icon=viser.Icon.PRESENTATION)
        self.link_md = gui.add_markdown("")
        with gui.add_folder("Class"):
            self.class_md = gui.add_markdown(
                "Start a class: students join with its code and each of their finished "
                "runs appears on your board.")
            self.start_btn = gui.add_button("Start a class", icon=viser.Icon.SCHOOL)
            self.send_btn = gui.add_button("Send this world to the class",
                                           icon=viser.Icon.SEND, visible=False)
            self.sent_md = gui.add_markdown("")
        self._wire()

    # -- links ----------------------------------------------------------------------------
    def base(self) -> str:
        v = self.view
        live = v.live
        return landing_base(handshake(live.server, v.client.client_id), live.rest_url,
                            live.host)

    def _wire(self) -> None:
        v = self.view

        @self.share_btn.on_click
        async def _(_e) -> None:
            v.submit(self.share)

        @self.follow_btn.on_click
        async def _(_e) -> None:
            v.submit(self.follow)

        @self.start_btn.on_click
        async def _(_e) -> None:
            v.submit(self.start_class)

        @self.send_btn.on_click
        async def _(_e) -> None:
            v.submit(self.send_to_class)

    def share(self) -> None:
        token = self.view.live.shares.put(self.view.session.world.scenario)
        self.link_md.content = ("Share link (a copy of the world as it is now):\n\n" +
                                _link(f"{self.base()}/?share={token}"))

    def follow(self) -> None:
        self.link_md.content = ("Follow link (this tab, read only, live):\n\n" +
                                _link(f"{self.base()}/?follow={self.view.session.id}"))

    # -- the class ------------------------------------------------------------------------
    def start_class(self) -> None:
        room = self.view.live.classroom
        c = room.create(self.view.session.id)
        self.teach(c.code, c.key)

    def teach(self, code: str, key: str) -> None:
        """This tab presents class `code` (started here, or reopened by its teacher
        link)."""
        self.code, self.key = code, key
        b = self.base()
        self.start_btn.visible = False
        self.send_btn.visible = True
        self.class_md.content = (
            f"Class **{code}** (you present it).\n\n"
            f"Students join: {_link(f'{b}/?class={code}')}\n\n"
            f"Watch this tab (projector, late-comers): {_link(f'{b}/?class={code}&follow')}"
            f"\n\nThe board: {_link(f'{b}/class/{code}')}\n\n"
            f"Your teacher link (keep it; it reopens this role): "
            f"{_link(f'{b}/?teach={code}&key={key}')}")

    def student(self, code: str, name: str) -> None:
        self.start_btn.visible = False
        self.class_md.content = (
            f"You are in class **{code}** as **{name}**: each run of yours that ends "
            f"appears on the teacher's board ({_link(f'{self.base()}/class/{code}')}).")

    def send_to_class(self) -> None:
        v = self.view
        live = v.live
        if self.code is None or self.key is None:
            self.sent_md.content = "Start a class first."
            return
        world = v.session.world.scenario
        try:
            n = live.classroom.send_world(self.code, self.key, world)
            students = set(live.classroom.get(self.code).students)
        except ClassError as exc:
            self.sent_md.content = str(exc)
            return
        for other in list(live.views.values()):
            s = getattr(other, "session", None)
            if getattr(other, "owns_session", True) and s is not None and s.id in students:
                other.submit(lambda o=other: _received(o, world.name))
        self.sent_md.content = (f"Sent **{world.name}** to {n} student tab"
                                f"{'' if n == 1 else 's'}.")


def _received(view: ClientView, name: str) -> None:
    view.files.after_load()
    view.notices.notify("A new world from your teacher", f"{name}: press Play.", "blue")


def attach(view: ClientView) -> None:
    """Fit the Share tab to the tab's role (student, teacher) once the view exists."""
    share = getattr(view.panel, "share", None)
    role = getattr(view, "role", None)
    if share is None or role is None:
        return
    room = view.live.classroom
    if role.kind == "class":
        c = room.get(role.arg)
        name = c.students.get(view.session.id, (role.name, None))[0]
        share.student(c.code, name)
    elif role.kind == "teach":
        share.teach(room.get(role.arg).code, role.key)
