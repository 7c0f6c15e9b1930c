"""The field layer: the ground image, the colour-mapped barrier h or arrival time t_c
(or plain water) with the obstacle cells, the cells the sonar found and, in local
sensing, unseen water dimmed.

The image is no larger than the screen needs (`render.image_stride`: a 1,001 x 1,001 grid
is sent as 501 x 501) and is sent only when what it shows changed, at most
`1 / PERIOD_S` times a second.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from server.frame import Frame
from server.live import render
from server.live.layers import FieldKind, ViewState

PERIOD_S = 0.25


class FieldLayer:
    def __init__(self, scene, state: ViewState, on_drag: Callable, on_legend: Callable):
        self.scene, self.state = scene, state
        self._on_drag, self._on_legend = on_drag, on_legend
        self.ground = None
        self._map_key: tuple | None = None
        self._key: tuple | None = None
        self._time = 0.0
        self._seen: np.ndarray | None = None
        self._seen_key: tuple | None = None
        self._seen_upto = 0

    def key(self, fr: Frame) -> tuple:
        """What the image shows; it is redrawn when this changes."""
        local = fr.scenario.sensing.mode == "local"
        moving = any(getattr(o, "moving", False) for o in fr.scenario.obstacles)
        per_step = local or (moving and self.state.field is FieldKind.BARRIER)
        return (self.state.field, fr.world_version, fr.run_version, fr.known_version,
                fr.steps if per_step else 0)

    def wants_field(self, fr: Frame | None) -> bool:
        """Whether the next frame should carry the fields (the image is due)."""
        if fr is None:
            return True
        return (self._needs_field(fr) and self.key(fr) != self._key
                and time.perf_counter() - self._time >= PERIOD_S)

    def _needs_field(self, fr: Frame) -> bool:
        # local sensing shows the known cells, which come with the fields
        return self.state.field is not FieldKind.NONE or fr.scenario.sensing.mode == "local"

    def update(self, fr: Frame) -> bool:
        m = fr.scenario.map
        stride = render.image_stride(m.shape)
        if self._map_key != (m.width, m.height, m.resolution):
            self._map_key = (m.width, m.height, m.resolution)
            ny, nx = -(-m.shape[0] // stride), -(-m.shape[1] // stride)
            self.ground = self.scene.add_image(
                "/ground", np.zeros((ny, nx, 3), np.uint8), render_width=m.width,
                render_height=m.height, position=(m.width / 2, m.height / 2, 0.0),
                format="jpeg", jpeg_quality=90, cast_shadow=False, receive_shadow=False)
            self.ground.on_drag("left")(self._on_drag)
            self._key = None
        key = self.key(fr)
        if key == self._key or (self._key is not None and
                                time.perf_counter() - self._time < PERIOD_S):
            return False
        kind = self.state.field
        if self._needs_field(fr) and fr.field is None:
            return False  # the fields come with a later frame
        self._key, self._time = key, time.perf_counter()
        local = fr.scenario.sensing.mode == "local"
        seen = render.pool(self._update_seen(fr), stride, "any") if local else None
        occ = render.pool(fr.occ, stride, "any")
        known = render.pool(fr.field.known, stride, "any") if local and fr.field else None
        vals = None
        if kind is FieldKind.BARRIER:
            vals = render.pool(fr.field.barrier, stride, "min")
        elif kind is FieldKind.ARRIVAL:
            vals = render.pool(fr.field.arrival_time, stride, "first")
        vr = render.field_range("h" if kind is FieldKind.BARRIER else "t_c", vals) \
            if vals is not None else None
        self.ground.image = render.ground_image(occ, known, seen, vals, vr)
        self._on_legend(kind, vr)
        return True

    def _update_seen(self, fr: Frame) -> np.ndarray:
        """Water the sonar has swept: disks along the main run's trail, added up."""
        sc = fr.scenario
        shape = sc.map.shape
        key = (fr.run_version, shape)
        if self._seen is None or self._seen_key != key:
            self._seen = np.zeros(shape, bool)
            self._seen_key, self._seen_upto = key, 0
        xy = fr.main.trail
        rng, res = sc.sensing.sonar_range, sc.map.resolution
        last = None
        for px, py in xy[max(0, self._seen_upto - 1):]:
            if last is None or math.dist(last, (px, py)) > 0.1 * rng:
                render.disk_mask(shape, res, px, py, rng, self._seen)
                last = (px, py)
        if len(xy):
            render.disk_mask(shape, res, xy[-1][0], xy[-1][1], rng, self._seen)
        self._seen_upto = len(xy)
        return self._seen
