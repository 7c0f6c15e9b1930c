"""The noisy sonar's layers (`sensing.noise`, local sensing), both of the main run:

- `DetectionsLayer`: the last scan's echoes as points (true echoes off by the range and
  bearing noise, and the false ones), sent once per scan;
- `EvidenceLayer`: the evidence map (planner/sensing/evidence.py) as a semi-transparent image
  over the ground: purple where echoes accumulated, deep purple above the threshold at
  which a node counts as a known obstacle; free water left clear. Sent once per scan,
  at most `1 / PERIOD_S` times a second, no larger than the screen needs.
"""

from __future__ import annotations

import time

import numpy as np

from server.live import render
from server.live.layers.overlays import Overlays
from server.live.layers.world import map_size
from server.session.frame import Frame

ECHO = (120, 230, 0)
EVIDENCE = (150, 40, 200)
PERIOD_S = 0.25
Z_ECHO, Z_EVIDENCE = 0.09, 0.03  # the evidence over the obstacle meshes (0.02)


def evidence_rgba(logodds: np.ndarray, threshold: float, stride: int = 1) -> np.ndarray:
    """(ny, nx, 4) uint8 image of a log-odds map: alpha 0 on free or unknown nodes, 90
    where the evidence is positive but not yet an obstacle, 200 above `threshold`
    (blocks of `stride` nodes keep their largest log-odds)."""
    lo = -render.pool(-logodds, stride, "min") if stride > 1 else logodds
    img = np.zeros(lo.shape + (4,), np.uint8)
    img[..., :3] = EVIDENCE
    img[..., 3] = np.where(lo > threshold, 200, np.where(lo > 0, 90, 0))
    return img


class DetectionsLayer:
    def __init__(self, scene, overlays: Overlays):
        self.scene, self.overlays = scene, overlays
        self._node = None
        self._key: tuple | None = None

    def update(self, fr: Frame) -> bool:
        sf = fr.main.sensing
        vis = self.overlays.shown("detections", fr.scenario) and sf is not None
        key = (fr.run_version, sf.scan if sf is not None else -1) if vis else None
        if key == self._key:
            return False
        self._key = key
        pts = sf.echoes if vis else np.zeros((0, 2))
        if self._node is None and not len(pts):
            return False
        xyz = np.column_stack([pts, np.full(len(pts), Z_ECHO)]).astype(np.float32)
        if not len(xyz):
            xyz = np.zeros((1, 3), np.float32)
        if self._node is not None:
            self._node.remove()
        self._node = self.scene.add_point_cloud(
            "/echoes", xyz, colors=ECHO, point_size=0.4 * map_size(fr.scenario),
            point_shape="circle", visible=bool(len(pts)))
        return True


class EvidenceLayer:
    def __init__(self, scene, overlays: Overlays):
        self.scene, self.overlays = scene, overlays
        self._node = None
        self._key: tuple | None = None
        self._map_key: tuple | None = None
        self._time = 0.0

    def update(self, fr: Frame) -> bool:
        sf = fr.main.sensing
        vis = (self.overlays.shown("evidence", fr.scenario) and sf is not None
               and sf.evidence is not None)
        if not vis:
            if self._node is not None and self._node.visible:
                self._node.visible = False
                self._key = None
                return True
            return False
        key = (fr.run_version, sf.scan)
        now = time.perf_counter()
        if key == self._key or now - self._time < PERIOD_S:
            return False
        self._key, self._time = key, now
        m = fr.scenario.map
        stride = render.image_stride(sf.evidence.shape)
        img = evidence_rgba(sf.evidence, sf.threshold, stride)
        mk = (m.width, m.height, img.shape)
        if self._node is None or mk != self._map_key:
            if self._node is not None:
                self._node.remove()
            self._map_key = mk
            self._node = self.scene.add_image(
                "/evidence", img, render_width=m.width, render_height=m.height,
                position=(m.width / 2, m.height / 2, Z_EVIDENCE), format="png",
                cast_shadow=False, receive_shadow=False)
        else:
            self._node.image = img
            self._node.visible = True
        return True
