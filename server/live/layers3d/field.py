"""The 3D field layer: the main run's barrier h (what its sonar has revealed, the movers
at the frame's time) as a horizontal slice at the vehicle's height, or as a vertical
section along the route (start to goal), or not at all: `FieldView` (the 3D view's
panel switches it).

The field is asked of the session only when what is shown would change: the world, the
runs, a scan that revealed something, the mode, and for the slice the vehicle's height
moved a quarter layer (with movers also every half second of simulated time); at most
`MAX_RATE` times a wall second, but at once for a new world, new runs or another
mode. The image is then re-sent only if its pixels changed.
"""

from __future__ import annotations

import time
from enum import Enum
from typing import Any

import numpy as np

from server.live.layers import ViewState
from server.live.layers3d import geometry as g3
from server.session.frame import Frame

MAX_RATE = 4.0  # field snapshots a second at most


class FieldView(Enum):
    SLICE = "slice at the vehicle's depth"
    SECTION = "section along the route"
    NONE = "none"


class FieldLayer3D:
    def __init__(self, scene, state: ViewState, clock=time.perf_counter):
        self.scene, self.state = scene, state
        self.mode = FieldView.SLICE
        self._clock = clock
        self._asked = 0.0
        self._key: tuple | None = None  # what the image shows
        self._node: Any = None
        self._node_key: tuple | None = None  # (world, mode) the node was made for
        self._rgb: np.ndarray | None = None
        self.shown: np.ndarray | None = None  # the values drawn (the tests read them)

    def set_mode(self, mode: FieldView) -> None:
        self.mode = mode
        self.state.changed()

    def _want(self, fr: Frame) -> tuple:
        sc = fr.scenario
        bucket = ()
        if self.mode is FieldView.SLICE and fr.main.z is not None:
            bucket = (round((fr.main.z - sc.map.depth.bottom) / (sc.map.depth.resolution / 4)),)
        movers = any(o.kind != "raster" and o.moving for o in sc.obstacles)
        tick = (int(fr.main.t * 2),) if movers else ()
        return (fr.world_version, fr.run_version, fr.known_version, self.mode, *bucket, *tick)

    def wants_field(self, prev: Frame) -> bool:
        if self.mode is FieldView.NONE:
            return False
        want = self._want(prev)
        if want == self._key:
            return False
        if self._key is None or (want[0], want[1], want[3]) != \
                (self._key[0], self._key[1], self._key[3]):
            return True  # a new world, new runs, another mode: at once
        return self._clock() - self._asked >= 1.0 / MAX_RATE

    def update(self, fr: Frame) -> bool:
        if self.mode is FieldView.NONE:
            if self._node is not None and self._node.visible:
                self._node.visible = False
                return True
            return False
        snap = fr.field
        if snap is None or not hasattr(snap, "grid") or snap.grid.shape[0] < 2:
            return False
        self._asked = self._clock()
        self._key = self._want(fr)
        sc, grid = fr.scenario, snap.grid
        if self.mode is FieldView.SLICE:
            z = fr.main.z if fr.main.z is not None else sc.start.z
            vals = g3.slice_values(snap.barrier, grid, z)
            w, h = sc.map.width, sc.map.height
            pose = ((w / 2, h / 2, z), (1.0, 0.0, 0.0, 0.0), w, h)
        else:
            xy = g3.route(sc)
            _, _, vals = g3.section_values(snap.barrier, grid, xy)
            pose = g3.section_pose(xy, grid.z0, grid.top)
        rgb = g3.field_rgb(vals)
        sent = False
        node_key = (fr.world_version, self.mode, rgb.shape)
        if self._node is None or node_key != self._node_key:
            if self._node is not None:
                self._node.remove()
            (cx, cy, cz), wxyz, w, h = pose
            self._node = self.scene.add_image(
                f"/f3/{fr.world_version}-{self.mode.name}", rgb, w, h, format="png",
                position=(cx, cy, cz), wxyz=wxyz, cast_shadow=False, receive_shadow=False)
            self._node_key, self._rgb = node_key, rgb
            sent = True
        else:
            if self._rgb is None or not np.array_equal(rgb, self._rgb):
                self._node.image = rgb
                self._rgb = rgb
                sent = True
            if self.mode is FieldView.SLICE and tuple(self._node.position) != pose[0]:
                self._node.position = pose[0]
                sent = True
        if not self._node.visible:
            self._node.visible = True
            sent = True
        self.shown = vals
        return sent
