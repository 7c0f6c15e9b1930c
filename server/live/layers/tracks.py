"""The tracks layer (`sensing.track_movers`): for each track of the main run, a cross at
its estimated position, its estimated velocity as an arrow (5 s of motion, as the true
obstacle's blue arrow beside it) and the k-sigma ellipse of its position covariance
(k = the planner's `k_sigma`, 2 when it has none or it is 0), all in one node, and, in
a thinner second node, that ellipse at the end of the planner's horizon where the track
is predicted to be then (the widest margin the barrier is inflated by); sent once per
planner step. The true obstacles stay drawn by the world layer.

The hull layer (`vehicle.radius`): a ring of the hull's radius around every run's
vehicle, at its drawn pose, moved when the vehicle moved about a pixel.
"""

from __future__ import annotations

import math

import numpy as np

from server.live import render
from server.live.layers import Z_VEH, drawn_pose, pixel_m
from server.live.layers.overlays import Overlays
from server.live.layers.world import map_size
from server.session.frame import Frame, TrackFrame

TRACK = (220, 0, 140)
HULL = (255, 220, 0)
Z_TRACK = 0.1
ARROW_S = 5.0  # seconds of motion an arrow shows


def ellipse_points(cx: float, cy: float, cov: np.ndarray, k: float, n: int = 48
                   ) -> np.ndarray:
    """(n + 1, 2) points of the k-sigma ellipse of a 2 x 2 covariance around (cx, cy)."""
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    unit = np.column_stack([np.cos(a), np.sin(a)]) * (k * np.sqrt(np.maximum(w, 0.0)))
    return unit @ v.T + (cx, cy)


def track_segments(tracks: tuple[TrackFrame, ...], k: float, cross: float) -> np.ndarray:
    """One (n, 2, 3) array of every track's cross, velocity arrow and ellipse."""
    segs = []
    for t in tracks:
        segs.append(render.polyline_segments(ellipse_points(t.x, t.y, t.cov, k), Z_TRACK))
        segs.append(render.arrow_segments(t.x, t.y, ARROW_S * t.vx, ARROW_S * t.vy,
                                          Z_TRACK))
        c = np.array([[[t.x - cross, t.y - cross, Z_TRACK], [t.x + cross, t.y + cross,
                                                                Z_TRACK]],
                      [[t.x - cross, t.y + cross, Z_TRACK], [t.x + cross, t.y - cross,
                                                                Z_TRACK]]], np.float32)
        segs.append(c)
    segs = [s for s in segs if len(s)]
    return np.concatenate(segs).astype(np.float32) if segs else np.zeros((0, 2, 3),
                                                                          np.float32)


def horizon_segments(tracks: tuple[TrackFrame, ...], k: float) -> np.ndarray:
    """The k-sigma ellipses at the end of the planner's horizon, where each track is
    predicted to be then: the widest margin the barrier is inflated by."""
    segs = [render.polyline_segments(ellipse_points(
        t.x + t.vx * t.horizon_s, t.y + t.vy * t.horizon_s, t.cov_horizon, k), Z_TRACK)
        for t in tracks if t.cov_horizon is not None and t.horizon_s > 0]
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3), np.float32)


def k_sigma(fr: Frame) -> float:
    k = fr.params.get("k_sigma", 0.0) or 0.0
    return float(k) if k > 0 else 2.0


class TracksLayer:
    def __init__(self, scene, overlays: Overlays):
        self.scene, self.overlays = scene, overlays
        self._node = self._far = None
        self._key: tuple | None = None

    def update(self, fr: Frame) -> bool:
        sf = fr.main.sensing
        vis = self.overlays.shown("tracks", fr.scenario) and sf is not None
        tracks = sf.tracks if vis else ()
        key = (fr.run_version, fr.main.k, k_sigma(fr), len(tracks)) if tracks else None
        if key == self._key:
            return False
        self._key = key
        if not tracks:
            shown = [h for h in (self._node, self._far) if h is not None and h.visible]
            for h in shown:
                h.visible = False
            return bool(shown)
        k = k_sigma(fr)
        near = track_segments(tracks, k, 0.4 * map_size(fr.scenario))
        far = horizon_segments(tracks, k)
        if self._node is None:
            self._node = self.scene.add_line_segments(
                "/tracks", near, TRACK, thickness=3.0, thickness_units="screen")
        else:
            self._node.points, self._node.visible = near, True
        if len(far) and self._far is None:
            self._far = self.scene.add_line_segments(
                "/tracks_horizon", far, TRACK, thickness=1.2, thickness_units="screen")
        elif self._far is not None:
            self._far.points = far if len(far) else near[:1]
            self._far.visible = bool(len(far))
        return True


class HullLayer:
    def __init__(self, scene, overlays: Overlays):
        self.scene, self.overlays = scene, overlays
        self._rings: list = []
        self._key: tuple | None = None
        self._poses: list[tuple[float, float]] = []

    def update(self, fr: Frame) -> bool:
        r = fr.scenario.vehicle.radius
        vis = self.overlays.shown("hull", fr.scenario) and r > 0
        key = (fr.run_version, r, len(fr.runs), vis)
        sent = False
        if key != self._key:
            self._key = key
            for h in self._rings:
                h.remove()
            self._rings, self._poses = [], []
            if vis:
                for j, run in enumerate(fr.runs):
                    x, y, _ = drawn_pose(fr, run)
                    self._rings.append(self.scene.add_line_segments(
                        f"/run{j}/hull", render.ring_segments(r, z=Z_VEH), HULL,
                        thickness=3.0, thickness_units="screen", position=(x, y, 0.0)))
                    self._poses.append((x, y))
            sent = True
        for j, h in enumerate(self._rings):
            x, y, _ = drawn_pose(fr, fr.runs[j])
            if math.dist(self._poses[j], (x, y)) >= pixel_m(fr):
                h.position = (x, y, 0.0)
                self._poses[j] = (x, y)
                sent = True
        return sent
