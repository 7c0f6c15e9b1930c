"""The field layer: the ground image, the colour-mapped barrier h or arrival time t_c
(or plain water) with the obstacle cells, the cells the sonar found and, in local
sensing, unseen water dimmed.

The image is at most `render.MAX_IMAGE_PX` a side (`render.image_stride`: a 1,001 x 1,001
grid is sent as 501 x 501; blocks keep their minimum h and any obstacle cell) and is
redrawn only when what it shows changed, at most `1 / PERIOD_S` times a second (less
often with many tabs: server/live/pacing.py, `RenderBudget.field_period`). A large
image is split into tiles of `render.TILE_PX` (501 x 501: 4 x 4), and only the tiles whose
pixels changed are sent: while a run plays on a large map, that is the few tiles the
sonar's disk swept, until the fields change.

Each field kind (h, t_c, none) has its own tile nodes, shown one kind at a time: choosing
another kind shows its nodes at once (no image to encode, send and decode; on a large map
that took 0.5-1 s), then brings them up to date, sending only the tiles that changed.
While the run is paused and the shown image has been current for `PREFETCH_IDLE_S`, the
hidden kinds are drawn too, one a tick, so that a switch while paused shows the current
image at once; while playing a switch first shows the kind as it was last drawn.
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.live import render
from server.live.layers import FieldKind, ViewState
from server.session.frame import Frame

PERIOD_S = 0.25
PREFETCH_IDLE_S = 1.0  # the shown image current this long, paused: draw the hidden kinds


@dataclass
class _TileSet:
    """One field kind's tile nodes and what they show."""

    tiles: list[tuple[slice, slice, object]] = field(default_factory=list)
    sent: list[np.ndarray | None] = field(default_factory=list)  # each tile's pixels
    key: tuple | None = None  # what the image shows (`FieldLayer.key`)
    fkey: tuple | None = None  # what its whole image was last computed from
    vr: tuple | None = None  # its colour range
    visible: bool = False


class ImageMemo:
    """Ground images shared by layers that draw the same frames (a follow hub's
    followers): the first to draw a frame's image computes it, the others take it. A frame
    is held by weak reference (the memo never keeps its fields alive); the last `size`
    images are kept, a few hundred KB each at most."""

    def __init__(self, size: int = 8):
        self._lock = threading.Lock()
        self._items: deque[tuple[weakref.ref, tuple, tuple]] = deque(maxlen=size)
        self.hits = self.misses = 0

    def get(self, fr: Frame, key: tuple, make: Callable[[], tuple]) -> tuple:
        with self._lock:
            for ref, k, v in self._items:
                if k == key and ref() is fr:
                    self.hits += 1
                    return v
        v = make()
        with self._lock:
            self.misses += 1
            self._items.append((weakref.ref(fr), key, v))
        return v


class FieldLayer:
    def __init__(self, scene, state: ViewState, on_drag: Callable, on_legend: Callable,
                 memo: ImageMemo | None = None,
                 period: Callable[[float], float] = lambda floor: floor):
        self.scene, self.state = scene, state
        self._period = period  # the rate limit from PERIOD_S (pacing.field_period)
        self._memo = memo  # shared with the layers drawing the same frames (followers)
        self._on_drag, self._on_legend = on_drag, on_legend
        self._sets: dict[FieldKind, _TileSet] = {}
        self.tiles_sent = 0  # tile images of the shown kind sent so far (benchmarks, tests)
        self.tiles_prefetched = 0  # tile images of hidden kinds sent so far
        self._legend: tuple | None = None
        self._seen_box: tuple | None = None
        self._map_key: tuple | None = None
        self._map, self._stride = None, 1
        self._time = 0.0  # when the shown kind was last drawn
        self._current_since = 0.0  # since when the shown kind's image is current
        self._last_drawn: FieldKind | None = None  # the kind `_seen_box` was taken for
        self._seen: np.ndarray | None = None
        self._seen_key: tuple | None = None
        self._seen_upto = 0
        self._contour_key: tuple | None = None
        self._contour_nodes = np.zeros((0, 0), bool)
        self.d_clip: float | None = None  # the barrier's clip distance last drawn (m)

    @property
    def tiles(self) -> list[tuple[slice, slice, object]]:
        """The shown kind's tiles: (rows, cols, image node)."""
        ts = self._sets.get(self.state.field)
        return ts.tiles if ts is not None else []

    def key(self, fr: Frame, kind: FieldKind | None = None) -> tuple:
        """What the image of `kind` (the shown one by default) shows; it is redrawn when
        this changes."""
        kind = self.state.field if kind is None else kind
        local = fr.scenario.sensing.mode == "local"
        moving = any(getattr(o, "moving", False) for o in fr.scenario.obstacles)
        per_step = local or (moving and kind is FieldKind.BARRIER)
        return (kind, fr.world_version, fr.run_version, fr.known_version,
                fr.steps if per_step else 0, fr.planner, repr(sorted(fr.params.items())))

    def _stale(self, fr: Frame, kind: FieldKind) -> bool:
        ts = self._sets.get(kind)
        return ts is None or ts.key != self.key(fr, kind)

    def _due(self, fr: Frame) -> bool:
        """The shown kind is to be drawn: stale, and a switch or past the rate limit."""
        ts = self._sets.get(self.state.field)
        return self._stale(fr, self.state.field) and (
            ts is None or ts.key is None or self._last_drawn is not self.state.field
            or time.perf_counter() - self._time >= self._period(PERIOD_S))

    def _prefetch_kind(self, fr: Frame, drawable: bool = False) -> FieldKind | None:
        """The hidden kind to draw now (paused, the shown image current for a while);
        with `drawable`, the first that `fr` carries the fields for."""
        if fr.playing or self._stale(fr, self.state.field) or \
                time.perf_counter() - self._current_since < PREFETCH_IDLE_S:
            return None
        return next((k for k in FieldKind if k is not self.state.field
                     and self._stale(fr, k) and (not drawable or self._has_field(fr, k))),
                    None)

    def wants_field(self, fr: Frame | None) -> bool:
        """Whether the next frame should carry the fields (an image is due)."""
        if fr is None:
            return True
        kind = self._prefetch_kind(fr) if not self._due(fr) else self.state.field
        return kind is not None and self._needs_field(fr, kind)

    def wants_arrival(self, fr: Frame | None = None) -> bool:
        """Whether the fields must carry T_C (shown, or drawn hidden while paused): a lazy
        T_C is completed for it."""
        return self.state.field is FieldKind.ARRIVAL or (
            fr is not None and self._prefetch_kind(fr) is FieldKind.ARRIVAL)

    @staticmethod
    def _needs_field(fr: Frame, kind: FieldKind) -> bool:
        # local sensing shows the known cells, which come with the fields
        return kind is not FieldKind.NONE or fr.scenario.sensing.mode == "local"

    def _has_field(self, fr: Frame, kind: FieldKind) -> bool:
        return not self._needs_field(fr, kind) or (fr.field is not None and not (
            kind is FieldKind.ARRIVAL and fr.field.arrival_time is None))

    def update(self, fr: Frame) -> bool:
        m = fr.scenario.map
        if self._map_key != (m.width, m.height, m.resolution):
            self._map_key = (m.width, m.height, m.resolution)
            self._reset(m)
        kind = self.state.field
        sent = self._show(kind)
        if self._due(fr):
            if not self._has_field(fr, kind):
                return sent  # the fields come with a later frame
            sent |= self._draw(fr, kind)
            self._time = self._current_since = time.perf_counter()
        elif (hidden := self._prefetch_kind(fr, drawable=True)) is not None:
            self._draw(fr, hidden)  # not shown: nothing on the map changed
        ts = self._sets.get(kind)
        if ts is not None and ts.key is not None and \
                (kind, ts.vr, self.d_clip) != self._legend:
            self._legend = (kind, ts.vr, self.d_clip)
            self._on_legend(kind, ts.vr)
            sent = True
        return sent

    def _reset(self, m) -> None:
        for ts in self._sets.values():
            for _, _, node in ts.tiles:
                node.remove()
        self._sets = {}
        self._map, self._stride = m, render.image_stride(m.shape)
        self._legend = None
        self._last_drawn = None

    def _show(self, kind: FieldKind) -> bool:
        """Only `kind`'s tiles visible (its nodes made on first use); whether any changed."""
        changed = False
        if kind not in self._sets:
            self._sets[kind] = self._build_tiles(kind)
        for k, ts in self._sets.items():
            if ts.visible != (k is kind):
                ts.visible = k is kind
                for _, _, node in ts.tiles:
                    node.visible = ts.visible
                changed = True
        return changed

    def _draw(self, fr: Frame, kind: FieldKind) -> bool:
        """Bring `kind`'s tiles up to `fr`, sending the tiles whose pixels changed."""
        if kind not in self._sets:
            self._sets[kind] = self._build_tiles(kind)
        ts, stride = self._sets[kind], self._stride
        ts.key = self.key(fr, kind)
        local = fr.scenario.sensing.mode == "local"
        seen = self._update_seen(fr) if local else None
        fkey = self._fields_key(fr, kind)
        # only the swept water changed since this kind's last drawing, the last one made
        partial = fkey == ts.fkey and local and self._last_drawn is kind
        self._last_drawn = kind
        if partial:  # redraw only the tiles the new sonar disks meet
            box, vr, rgb = self._seen_box, ts.vr, None
            todo = [k for k, (rows, cols, _) in enumerate(ts.tiles)
                    if box is not None and _meets(box, rows, cols, stride)]
        else:
            rgb, vr = self._image(fr, kind, seen, slice(None), slice(None), None)
            ts.fkey, ts.vr = fkey, vr
            todo = list(range(len(ts.tiles)))
        sent = False
        for k in todo:
            rows, cols, node = ts.tiles[k]
            if rgb is None:
                tile = self._image(fr, kind, seen, slice(rows.start * stride,
                                                         rows.stop * stride),
                                   slice(cols.start * stride, cols.stop * stride), vr)[0]
            else:
                tile = rgb[rows, cols]
            if ts.sent[k] is None or not np.array_equal(tile, ts.sent[k]):
                node.image = np.ascontiguousarray(tile)
                ts.sent[k] = tile.copy()
                if ts.visible:
                    self.tiles_sent += 1
                else:
                    self.tiles_prefetched += 1
                sent = True
        return sent and ts.visible

    def _fields_key(self, fr: Frame, kind: FieldKind) -> tuple:
        """What the image shows apart from the swept water (which `_update_seen` tracks):
        the fields (the planner and its parameters make them) and the obstacle cells
        (moving obstacles move them every step)."""
        moving = any(getattr(o, "moving", False) for o in fr.scenario.obstacles)
        return (kind, fr.world_version, fr.run_version, fr.known_version,
                fr.steps if moving else 0, fr.planner, repr(sorted(fr.params.items())))

    def _image(self, fr: Frame, kind: FieldKind, seen: np.ndarray | None, rows: slice,
               cols: slice, vr: tuple | None) -> tuple[np.ndarray, tuple | None]:
        """The ground image of the nodes [rows, cols] (block-aligned), and the field's
        colour range (`vr`, or found from these nodes when None)."""
        if self._memo is None:
            return self._make_image(fr, kind, seen, rows, cols, vr)
        sw = None if seen is None else hashlib.blake2b(
            np.packbits(seen[rows, cols]).tobytes(), digest_size=16).digest()
        key = (kind, rows.start, rows.stop, cols.start, cols.stop, vr, self._stride, sw)
        return self._memo.get(fr, key,
                              lambda: self._make_image(fr, kind, seen, rows, cols, vr))

    def _make_image(self, fr: Frame, kind: FieldKind, seen: np.ndarray | None,
                    rows: slice, cols: slice, vr: tuple | None
                    ) -> tuple[np.ndarray, tuple | None]:
        stride = self._stride
        local = fr.scenario.sensing.mode == "local"
        occ = render.pool(fr.occ[rows, cols], stride, "any")
        known = render.pool(fr.field.known[rows, cols], stride, "any") \
            if local and fr.field else None
        vals = contour = None
        if kind is FieldKind.BARRIER:
            vals = render.pool(fr.field.barrier[rows, cols], stride, "min")
            contour = render.pool(self._contour(fr)[rows, cols], stride, "any")
        elif kind is FieldKind.ARRIVAL:
            vals = render.pool(fr.field.arrival_time[rows, cols], stride, "first")
        if vals is not None and vr is None:
            vr = render.field_range("h" if kind is FieldKind.BARRIER else "t_c", vals)
        sw = render.pool(seen[rows, cols], stride, "any") if seen is not None else None
        return render.ground_image(occ, known, sw, vals, vr, contour), vr

    def _contour(self, fr: Frame) -> np.ndarray:
        """The barrier's d_clip line on the node grid (render.clip_contour), kept while
        the fields it comes from are the same."""
        key = self._fields_key(fr, FieldKind.BARRIER)
        if self._contour_key != key:
            self._contour_key, self._contour_nodes = key, render.clip_contour(
                fr.field.barrier)
            self.d_clip = fr.field.d_clip
        return self._contour_nodes

    def _build_tiles(self, kind: FieldKind) -> _TileSet:
        """`kind`'s ground as tiles of the (ny, nx) image, each an image node placed where
        its pixels lie on the map (one node for a small map), hidden until shown."""
        m, stride = self._map, self._stride
        ny, nx = -(-m.shape[0] // stride), -(-m.shape[1] // stride)
        px_w, px_h = m.width / nx, m.height / ny  # metres per image pixel
        ey, ex = render.tile_edges(ny), render.tile_edges(nx)
        one = len(ey) == 2 and len(ex) == 2
        ts = _TileSet()
        name = kind.name.lower()
        for y0, y1 in zip(ey[:-1], ey[1:], strict=True):
            for x0, x1 in zip(ex[:-1], ex[1:], strict=True):
                node = self.scene.add_image(
                    f"/ground/{name}" if one else f"/ground/{name}_{y0 // render.TILE_PX}_"
                    f"{x0 // render.TILE_PX}", np.zeros((y1 - y0, x1 - x0, 3), np.uint8),
                    render_width=(x1 - x0) * px_w, render_height=(y1 - y0) * px_h,
                    position=((x0 + x1) / 2 * px_w, (y0 + y1) / 2 * px_h, 0.0),
                    format="jpeg", jpeg_quality=90, cast_shadow=False,
                    receive_shadow=False, visible=False)
                node.on_drag("left")(self._on_drag)
                ts.tiles.append((slice(y0, y1), slice(x0, x1), node))
                ts.sent.append(None)
        return ts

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
