"""The tab's camera: top-down over the map (or zoomed onto the vehicle in the
inside-one-step view; in presenter mode zoomed in and following the vehicle), held
there: if the user orbits it, it snaps back. `track()`, every render tick, re-aims it
when where it should look moved by about a pixel (the vehicle it follows, a zoom)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from server.live.layers import camera_view

# The view (server/live/view.py) owns the camera, so it is typed here by name only.
ClientView = Any

FOV_DEG = 16.0


class Camera:
    def __init__(self, view: ClientView):
        self.view = view
        self._updates = 0
        self._aimed: np.ndarray | None = None  # (x, y, height) it was last set to
        self.orbit: Any = None  # a 3D world's view (view3d.View3D): orbits, not held
        cam = view.client.camera

        @cam.on_update
        async def _(c) -> None:
            self._updates += 1
            if self.orbit is None and self._updates > 3 and self._off(c):
                self.set()

    def _goal(self) -> tuple[np.ndarray, np.ndarray]:
        cx, cy, span = camera_view(self.view.last_frame, self.view.state)
        dist = span / (2 * math.tan(math.radians(FOV_DEG) / 2))
        return np.array([cx, cy - 0.1, dist]), np.array([cx, cy, 0.0])

    def track(self) -> None:
        """Re-aim if the goal moved by more than about a pixel (span / 1000)."""
        if self.orbit is not None:
            return
        pos, look = self._goal()
        now = np.array([look[0], look[1], pos[2]])
        if self._aimed is None or np.abs(now - self._aimed).max() > 1e-3 * pos[2]:
            self.set()

    def set(self) -> None:
        if self.orbit is not None:
            self.orbit.set_camera()
            return
        pos, look = self._goal()
        self._aimed = np.array([look[0], look[1], pos[2]])
        client = self.view.client
        cam = client.camera
        with client.atomic():
            cam.fov = math.radians(FOV_DEG)
            # the narrow view puts the camera 3.6 map-heights up: past viser's default far
            # plane (1,000 m) for a map over ~270 m, which would then draw nothing
            far = max(1000.0, 2.0 * float(pos[2]))
            if cam.far != far:
                cam.far = far
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(pos)
            cam.look_at = tuple(look)

    def _off(self, cam) -> bool:
        pos, look = self._goal()
        return (np.linalg.norm(np.asarray(cam.position) - pos) > 0.02 * pos[2]
                or np.linalg.norm(np.asarray(cam.look_at) - look) > 0.02 * pos[2])
