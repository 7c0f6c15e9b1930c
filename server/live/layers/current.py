"""The current layer: the water's velocity (`environment.current`) as arrows on a coarse
lattice over the map, their length proportional to the speed (one lattice step per
`scale` m/s), sent again only when the world changes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from server.live import render
from server.live.layers import Z_MARK
from server.live.layers.overlays import Overlays
from server.session.frame import Frame

COLOUR = (0, 190, 255)
REF_SPEED = 1.0  # m/s drawn one lattice step long (faster currents: the fastest is)


def arrows(lattice: np.ndarray, step: float) -> tuple[np.ndarray, float]:
    """Arrow segments (n, 2, 3) of a lattice (m, 4: x, y, vx, vy) whose cells are `step`
    m wide, and the speed (m/s) that is drawn one step long."""
    speed = np.hypot(lattice[:, 2], lattice[:, 3])
    scale = max(REF_SPEED, float(speed.max()) if speed.size else 0.0)
    k = 0.9 * step / scale
    segs = [render.arrow_segments(x - 0.5 * k * vx, y - 0.5 * k * vy, k * vx, k * vy,
                                  Z_MARK) for x, y, vx, vy in lattice]
    segs = [s for s in segs if len(s)]
    if not segs:
        return np.zeros((0, 2, 3), np.float32), scale
    return np.concatenate(segs), scale


class CurrentLayer:
    def __init__(self, scene, overlays: Overlays,
                 on_legend: Callable[[str], None] | None = None):
        self.scene, self.overlays = scene, overlays
        self._on_legend = on_legend
        self._node = None
        self._world = -1
        self._shown: bool | None = None

    def update(self, fr: Frame) -> bool:
        sent = False
        if fr.world_version != self._world:
            self._world = fr.world_version
            lat = fr.current_arrows
            segs, legend = np.zeros((0, 2, 3), np.float32), "Still water."
            if lat is not None:
                m = fr.scenario.map
                step = max(m.width, m.height) / 12
                segs, scale = arrows(lat, step)
                vmax = float(np.hypot(lat[:, 2], lat[:, 3]).max())
                legend = (f"**Current**: up to {vmax:.2f} m/s; an arrow one lattice step "
                          f"({step:.1f} m) long is {scale:.2f} m/s.")
            if self._node is not None:
                self._node.remove()
                self._node = None
            if len(segs):
                self._node = self.scene.add_line_segments(
                    "/current", segs, COLOUR, thickness=3.0, thickness_units="screen",
                    visible=self.overlays.shown("current", fr.scenario))
            self._shown = None
            if self._on_legend is not None:
                self._on_legend(legend)
            sent = True
        vis = self.overlays.shown("current", fr.scenario)
        if self._node is not None and vis != self._shown:
            self._node.visible = vis
            sent = True
        self._shown = vis
        return sent


def beyond_layers(scene, controls) -> list:
    """The beyond-the-paper layers of one tab, switched by its `BeyondControls`
    (server/live/beyond_panel.py): current, echoes, evidence, tracks, hull."""
    from server.live.layers.detections import DetectionsLayer, EvidenceLayer
    from server.live.layers.tracks import HullLayer, TracksLayer

    ov = controls.overlays
    return [CurrentLayer(scene, ov, controls.current_legend), EvidenceLayer(scene, ov),
            DetectionsLayer(scene, ov), TracksLayer(scene, ov), HullLayer(scene, ov)]
