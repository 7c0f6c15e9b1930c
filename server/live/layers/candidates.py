"""The candidates layer ("inside one step"): at a paused step, every (u, r) rollout the
MPC weighed, coloured by the barrier test, and the chosen one in white. The rollouts that
break the barrier are drawn thick, in red, above the others, and the obstacle nearest to
them is kept in the zoomed view (`ViewState.focus`). The strokes are removed when the box
is unticked, the run plays, or the world or the runs change."""

from __future__ import annotations

import numpy as np

from server.live import render
from server.live.layers import Z_VEH, ViewState, draw_tol
from server.live.layers.palette import palette
from server.session.frame import Frame

Z_CAND = Z_VEH + 0.05  # above the vehicle: the fan starts at its centre

OK, BARRIER_ONLY, BREAKS = (40, 200, 60), (250, 180, 0), (240, 20, 20)
THIN, THICK = 2.0, 6.0  # screen pixels: the rollouts that keep the barrier, those that break it


def candidate_colours(c: dict) -> list[tuple[int, int, int]]:
    ok, nr = c["cbf_ok"], c["no_reversing_ok"]
    return [OK if ok[k] and nr[k] else (BARRIER_ONLY if ok[k] else BREAKS)
            for k in range(len(ok))]


class CandidatesLayer:
    def __init__(self, scene, state: ViewState):
        self.scene, self.state = scene, state
        self._key: tuple | None = None
        self._nodes: list = []
        self.shown: Frame | None = None  # the frame whose candidates are on the map

    def key(self, fr: Frame) -> tuple | None:
        if not self.state.show_candidates or fr.playing:
            return None
        return (fr.steps, fr.world_version, fr.run_version)

    def wants_candidates(self, fr: Frame | None) -> bool:
        return fr is not None and self.key(fr) is not None and self.key(fr) != self._key

    def _clear(self) -> None:
        for h in self._nodes:
            h.remove()
        self._nodes = []

    def update(self, fr: Frame) -> bool:
        key = self.key(fr)
        if key == self._key:
            return False
        if key is not None and fr.candidates is None and fr.candidates_error is None:
            return False  # they come with a later frame
        self._key = key
        self._clear()
        self.shown = fr if key is not None else None
        c = fr.candidates
        if key is None or c is None or c["x"].size == 0:
            self._focus(None)
            return True
        X, Y = c["x"], c["y"]
        self._focus(broken_obstacle(fr, c))  # before the tolerance: the view may widen
        tol = draw_tol(fr, self.state)  # each rollout within half a pixel, fewer segments
        lw = palette(self.state).line_scale
        breaks = ~np.asarray(c["cbf_ok"], bool)
        for name, group, width, z in (("/cands", ~breaks, THIN, Z_CAND),
                                      ("/cands_broken", breaks, THICK, Z_CAND + 0.005)):
            segs, cols = [], []
            for k, col in enumerate(candidate_colours(c)):
                if group[k]:
                    s = render.polyline_segments(np.column_stack([X[k], Y[k]]), z, tol)
                    segs.append(s)
                    cols.append(np.tile(np.array(col, np.uint8), (len(s), 2, 1)))
            if segs:
                self._nodes.append(self.scene.add_line_segments(
                    name, np.concatenate(segs), np.concatenate(cols), thickness=width * lw,
                    thickness_units="screen"))
        k = c["chosen"]
        if k is not None:
            self._nodes.append(self.scene.add_line_segments(
                "/cands_chosen", render.polyline_segments(np.column_stack([X[k], Y[k]]),
                                                          Z_CAND + 0.01, tol), (255, 255, 255),
                thickness=5.0 * lw, thickness_units="screen"))
        return True

    def _focus(self, point: tuple[float, float] | None) -> None:
        if point != self.state.focus:
            self.state.focus = point
            self.state.changed()  # the camera widens to keep it in view


def broken_obstacle(fr: Frame, c: dict) -> tuple[float, float] | None:
    """The obstacle point (a cell of the world's obstacles) nearest to the rollouts that
    break the barrier, None when none breaks it or no obstacle is near."""
    bad = ~np.asarray(c["cbf_ok"], bool)
    if not bad.any():
        return None
    pts = np.column_stack([np.ravel(c["x"][bad]), np.ravel(c["y"][bad])])
    res = fr.scenario.map.resolution
    reach = 10.0 + float(np.ptp(pts, axis=0).max())  # a window around the rollouts
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    ny, nx = fr.occ.shape
    i0, i1 = max(0, int(lo[1] / res)), min(ny, int(hi[1] / res) + 2)
    j0, j1 = max(0, int(lo[0] / res)), min(nx, int(hi[0] / res) + 2)
    cells = np.argwhere(fr.occ[i0:i1, j0:j1])
    if len(cells) == 0:
        return None
    xy = np.column_stack([(cells[:, 1] + j0) * res, (cells[:, 0] + i0) * res])
    from scipy.spatial import cKDTree  # not before the server answers

    dist, idx = cKDTree(xy).query(pts)
    p = xy[idx[int(np.argmin(dist))]]
    return float(p[0]), float(p[1])
