"""Presenter mode: the live view on a projector, for a class.

On: the map's high-contrast palette (server/live/layers/palette.py: darker shapes,
saturated runs, a black sonar ring, lines twice as wide), every label on the map at
`Label scale` (1 to 3 times; at the half resolution of a software-rendered page the
obstacle numbers are legible from 2x), the camera following the vehicle, zoomed in
(`Zoom`, 1 to 8 times; by default so that about 120 m of map is in view: 4x on a 500 m
map), and the notifications beside the panel, off the map.

Turned on by the View tab's *Presenter mode* switch, or by the page's address: the
landing page's `?presenter=1` (with `&labels=2` and `&zoom=4`, optional) reaches the
tab as its websocket's query (server/live/links.py), e.g. `/?presenter=1` or
`/teach/CODE?key=...&presenter=1`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

from server.live.layers import whole_span
from server.session.frame import Frame

# The view (server/live/view.py) owns this, so it is typed here by name only.
ClientView = Any

LABELS = (1.0, 3.0, 0.25)  # Label scale: min, max, step (1 outside presenter mode)
PRESENTER_LABELS = 2.0  # presenter mode's label scale unless one was chosen
ZOOM = (1.0, 8.0, 0.5)  # Zoom: min, max, step
VIEW_M = 120.0  # presenter mode's default zoom shows about this much map (m)

# Presenter mode's CSS: the notifications at the bottom right, over the panel, off the map
CSS = ("<style>.mantine-Notifications-root{left:auto!important;right:0.5em!important;"
       "top:auto!important;bottom:0.5em!important;"
       "--notifications-container-width:22em!important}</style>")


@dataclass(frozen=True)
class Options:
    """What the page's address asks of presenter mode (None: not said)."""

    on: bool = False
    labels: float | None = None
    zoom: float | None = None


def _number(q: dict[str, str], key: str, lo: float, hi: float) -> float | None:
    try:
        return min(max(float(q[key]), lo), hi)
    except (KeyError, ValueError):
        return None


def options(path: str | None) -> Options:
    """Presenter mode's options in a websocket path's query (`presenter=1`, `labels=2`,
    `zoom=4`); values out of range are clamped, unreadable ones ignored."""
    q = {k: v[-1] for k, v in parse_qs(urlsplit(path or "/").query).items() if v}
    on = q.get("presenter", "").lower() in ("1", "true", "yes", "on")
    return Options(on, _number(q, "labels", *LABELS[:2]), _number(q, "zoom", *ZOOM[:2]))


def default_zoom(fr: Frame) -> float:
    """About `VIEW_M` metres of map in view (1 on a 100 m map), on the slider's steps."""
    z = whole_span(fr) / VIEW_M
    return min(max(round(z / ZOOM[2]) * ZOOM[2], ZOOM[0]), ZOOM[1])


class PresenterControls:
    """The View tab's presenter folder: the switch, and the label scale, following the
    vehicle and the zoom (each usable on its own too)."""

    def __init__(self, view: ClientView):
        self.view = view
        self._css = None
        self._zoom = 1.0
        self._lock = threading.Lock()  # apply() from the tab's thread and viser's loop

    def section(self, fr: Frame) -> None:
        gui = self.view.client.gui
        self._zoom = default_zoom(fr)
        with gui.add_folder("Presenter mode"):
            self.on_cb = gui.add_checkbox(
                "Presenter mode", False, hint="For a projector: high contrast, large "
                "labels, the camera on the vehicle, notifications beside the panel")
            self.labels_sl = gui.add_slider("Label scale", *LABELS, 1.0, hint="The labels "
                                            "on the map (obstacle numbers, run names, "
                                            "read-out)")
            self.follow_cb = gui.add_checkbox("Follow the vehicle", False,
                                              hint="The camera keeps the vehicle in view")
            self.zoom_sl = gui.add_slider("Zoom", *ZOOM, 1.0, hint="1: the whole map")
        self._wire()

    def _wire(self) -> None:
        async def presenter(e) -> None:
            # the user's switch only: apply() sets the switch itself, and viser calls this
            # for that too, on its event loop, while the first apply() may still be
            # running on the tab's thread (both added the CSS, one stayed after "off")
            if e.client is not None:
                self.apply(bool(self.on_cb.value))

        async def sync(_e) -> None:
            self._sync()

        self.on_cb.on_update(presenter)
        for handle in (self.labels_sl, self.follow_cb, self.zoom_sl):
            handle.on_update(sync)

    def _sync(self) -> None:
        """The tab's state from the widgets (a user's change, or the panel's own)."""
        st = self.view.state
        now = (float(self.labels_sl.value), bool(self.follow_cb.value),
               float(self.zoom_sl.value))
        if (st.label_scale, st.follow_vehicle, st.zoom) != now:
            st.label_scale, st.follow_vehicle, st.zoom = now
            st.changed()

    def start(self, opts: Options) -> None:
        """Presenter mode as the page's address asks (nothing when it does not)."""
        if not opts.on:
            return
        self.apply(True, opts.labels, opts.zoom)

    def apply(self, on: bool, labels: float | None = None, zoom: float | None = None
              ) -> None:
        """Presenter mode on: its palette and CSS, the labels at `labels` (else 2x if at
        1x), the camera following the vehicle at `zoom` (else the map's default if at
        1x). Off: the plain view (labels 1x, the whole map)."""
        with self._lock:
            self._apply(on, labels, zoom)

    def _apply(self, on: bool, labels: float | None, zoom: float | None) -> None:
        st, gui = self.view.state, self.view.client.gui
        if on == st.presenter and labels is None and zoom is None:
            return
        if self.on_cb.value != on:
            self.on_cb.value = on
        if on:
            self.labels_sl.value = labels if labels is not None else (
                PRESENTER_LABELS if self.labels_sl.value == 1.0 else self.labels_sl.value)
            self.zoom_sl.value = zoom if zoom is not None else (
                self._zoom if self.zoom_sl.value == 1.0 else self.zoom_sl.value)
            self.follow_cb.value = True
            if self._css is None:
                self._css = gui.add_html(CSS)
        else:
            self.labels_sl.value, self.zoom_sl.value = 1.0, 1.0
            self.follow_cb.value = False
            if self._css is not None:
                self._css.remove()
                self._css = None
        st.presenter = on
        self._sync()
        st.changed()
