"""The field layer: the ground image, the colour-mapped barrier h or arrival time t_c
(or plain water) with the obstacle cells, the cells the sonar found and, in local
sensing, unseen water dimmed.

The image is at most `render.MAX_IMAGE_PX` a side (`render.image_stride`: a 1,001 x 1,001
grid is sent as 501 x 501; blocks keep their minimum h and any obstacle cell) and is
redrawn only when what it shows changed, at most `1 / PERIOD_S` times a second. A large
image is split into tiles of `render.TILE_PX` (501 x 501: 4 x 4), and only the tiles whose
pixels changed are sent: while a run plays on a large map, that is the few tiles the
sonar's disk swept, until the fields change.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from server.live import render
from server.live.layers import FieldKind, ViewState
from server.session.frame import Frame

PERIOD_S = 0.25


class FieldLayer:
    def __init__(self, scene, state: ViewState, on_drag: Callable, on_legend: Callable):
        self.scene, self.state = scene, state
        self._on_drag, self._on_legend = on_drag, on_legend
        self.tiles: list[tuple[slice, slice, object]] = []  # (rows, cols, image node)
        self._sent: list[np.ndarray | None] = []  # the pixels each tile shows
        self.tiles_sent = 0  # tile images sent so far (benchmarks, tests)
        self._legend: tuple | None = None
        self._fkey: tuple | None = None  # what the whole image was last computed from
        self._vr: tuple | None = None
        self._seen_box: tuple | None = None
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

    def wants_arrival(self) -> bool:
        """Whether the fields must carry T_C (shown): a lazy T_C is completed for it."""
        return self.state.field is FieldKind.ARRIVAL

    def _needs_field(self, fr: Frame) -> bool:
        # local sensing shows the known cells, which come with the fields
        return self.state.field is not FieldKind.NONE or fr.scenario.sensing.mode == "local"

    def update(self, fr: Frame) -> bool:
        m = fr.scenario.map
        stride = render.image_stride(m.shape)
        if self._map_key != (m.width, m.height, m.resolution):
            self._map_key = (m.width, m.height, m.resolution)
            self._build_tiles(m, stride)
            self._key = self._legend = self._fkey = None
        key = self.key(fr)
        if key == self._key or (self._key is not None and
                                time.perf_counter() - self._time < PERIOD_S):
            return False
        kind = self.state.field
        if self._needs_field(fr) and (fr.field is None or (
                kind is FieldKind.ARRIVAL and fr.field.arrival_time is None)):
            return False  # the fields come with a later frame
        self._key, self._time = key, time.perf_counter()
        local = fr.scenario.sensing.mode == "local"
        seen = self._update_seen(fr) if local else None
        fkey = self._fields_key(fr)
        partial = fkey == self._fkey and local  # only the swept water changed
        if partial:  # redraw only the tiles the new sonar disks meet
            box, vr, rgb = self._seen_box, self._vr, None
            todo = [k for k, (rows, cols, _) in enumerate(self.tiles)
                    if box is not None and _meets(box, rows, cols, stride)]
        else:
            rgb, vr = self._image(fr, seen, stride, slice(None), slice(None), None)
            self._fkey, self._vr = fkey, vr
            todo = list(range(len(self.tiles)))
        sent = False
        for k in todo:
            rows, cols, node = self.tiles[k]
            if rgb is None:
                tile = self._image(fr, seen, stride, slice(rows.start * stride,
                                                           rows.stop * stride),
                                   slice(cols.start * stride, cols.stop * stride), vr)[0]
            else:
                tile = rgb[rows, cols]
            if self._sent[k] is None or not np.array_equal(tile, self._sent[k]):
                node.image = np.ascontiguousarray(tile)
                self._sent[k] = tile.copy()
                self.tiles_sent += 1
                sent = True
        if (kind, vr) != self._legend:
            self._legend = (kind, vr)
            self._on_legend(kind, vr)
            sent = True
        return sent

    def _fields_key(self, fr: Frame) -> tuple:
        """What the image shows apart from the swept water (which `_update_seen` tracks):
        the fields (the planner and its parameters make them) and the obstacle cells
        (moving obstacles move them every step)."""
        moving = any(getattr(o, "moving", False) for o in fr.scenario.obstacles)
        return (self.state.field, fr.world_version, fr.run_version, fr.known_version,
                fr.steps if moving else 0, fr.planner, repr(sorted(fr.params.items())))

    def _image(self, fr: Frame, seen: np.ndarray | None, stride: int, rows: slice,
               cols: slice, vr: tuple | None) -> tuple[np.ndarray, tuple | None]:
        """The ground image of the nodes [rows, cols] (block-aligned), and the field's
        colour range (`vr`, or found from these nodes when None)."""
        kind = self.state.field
        local = fr.scenario.sensing.mode == "local"
        occ = render.pool(fr.occ[rows, cols], stride, "any")
        known = render.pool(fr.field.known[rows, cols], stride, "any") \
            if local and fr.field else None
        vals = None
        if kind is FieldKind.BARRIER:
            vals = render.pool(fr.field.barrier[rows, cols], stride, "min")
        elif kind is FieldKind.ARRIVAL:
            vals = render.pool(fr.field.arrival_time[rows, cols], stride, "first")
        if vals is not None and vr is None:
            vr = render.field_range("h" if kind is FieldKind.BARRIER else "t_c", vals)
        sw = render.pool(seen[rows, cols], stride, "any") if seen is not None else None
        return render.ground_image(occ, known, sw, vals, vr), vr

    def _build_tiles(self, m, stride: int) -> None:
        """The ground as tiles of the (ny, nx) image, each an image node placed where its
        pixels lie on the map (one node for a small map)."""
        for _, _, node in self.tiles:
            node.remove()
        ny, nx = -(-m.shape[0] // stride), -(-m.shape[1] // stride)
        px_w, px_h = m.width / nx, m.height / ny  # metres per image pixel
        ey, ex = render.tile_edges(ny), render.tile_edges(nx)
        one = len(ey) == 2 and len(ex) == 2
        self.tiles, self._sent = [], []
        for y0, y1 in zip(ey[:-1], ey[1:], strict=True):
            for x0, x1 in zip(ex[:-1], ex[1:], strict=True):
                node = self.scene.add_image(
                    "/ground" if one else f"/ground_{y0 // render.TILE_PX}_"
                    f"{x0 // render.TILE_PX}", np.zeros((y1 - y0, x1 - x0, 3), np.uint8),
                    render_width=(x1 - x0) * px_w, render_height=(y1 - y0) * px_h,
                    position=((x0 + x1) / 2 * px_w, (y0 + y1) / 2 * px_h, 0.0),
                    format="jpeg", jpeg_quality=90, cast_shadow=False,
                    receive_shadow=False)
                node.on_drag("left")(self._on_drag)
                self.tiles.append((slice(y0, y1), slice(x0, x1), node))
                self._sent.append(None)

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
        swept = list(xy[max(0, self._seen_upto - 1):])
        for px, py in swept:
            if last is None or math.dist(last, (px, py)) > 0.1 * rng:
                render.disk_mask(shape, res, px, py, rng, self._seen)
                last = (px, py)
        if len(xy):
            render.disk_mask(shape, res, xy[-1][0], xy[-1][1], rng, self._seen)
            swept.append(xy[-1])
        # the nodes these disks may have changed: (row0, row1, col0, col1)
        self._seen_box = None if not swept else (
            int((min(p[1] for p in swept) - rng) / res) - 1,
            int((max(p[1] for p in swept) + rng) / res) + 2,
            int((min(p[0] for p in swept) - rng) / res) - 1,
            int((max(p[0] for p in swept) + rng) / res) + 2)
        self._seen_upto = len(xy)
        return self._seen


def _meets(box: tuple[int, int, int, int], rows: slice, cols: slice, stride: int) -> bool:
    """Whether the node box (row0, row1, col0, col1) meets the tile's pixels [rows, cols]."""
    r0, r1, c0, c1 = box
    return (r0 < rows.stop * stride and r1 > rows.start * stride
            and c0 < cols.stop * stride and c1 > cols.start * stride)
