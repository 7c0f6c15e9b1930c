"""The candidates layer ("inside one step"): at a paused step, every (u, r) rollout the
MPC weighed, coloured by the barrier test, and the chosen one in white. Both strokes are
removed when the box is unticked, the run plays, or the world or the runs change."""

from __future__ import annotations

import numpy as np

from server.live import render
from server.live.layers import Z_VEH, ViewState, draw_tol
from server.session.frame import Frame

Z_CAND = Z_VEH + 0.05  # above the vehicle: the fan starts at its centre

OK, BARRIER_ONLY, BREAKS = (40, 200, 60), (250, 180, 0), (230, 30, 30)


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
            return True
        X, Y = c["x"], c["y"]
        tol = draw_tol(fr, self.state)  # each rollout within half a pixel, fewer segments
        segs, cols = [], []
        for k, col in enumerate(candidate_colours(c)):
            s = render.polyline_segments(np.column_stack([X[k], Y[k]]), Z_CAND, tol)
            segs.append(s)
            cols.append(np.tile(np.array(col, np.uint8), (len(s), 2, 1)))
        self._nodes.append(self.scene.add_line_segments(
            "/cands", np.concatenate(segs), np.concatenate(cols), thickness=3.0,
            thickness_units="screen"))
        k = c["chosen"]
        if k is not None:
            self._nodes.append(self.scene.add_line_segments(
                "/cands_chosen", render.polyline_segments(np.column_stack([X[k], Y[k]]),
                                                          Z_CAND + 0.01, tol), (255, 255, 255),
                thickness=5.0, thickness_units="screen"))
        return True
