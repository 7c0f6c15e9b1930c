"""Presenter mode's parts without a browser: the address's options, the camera's view
(zoom, following, the inside-one-step focus), the barrier's d_clip line and the compare
labels' placement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from server.live import render
from server.live.layers import ViewState, camera_view, whole_span
from server.live.layers.runs import CHAR_PX, LABEL_PX, RunsLayer
from server.live.presenter import default_zoom, options
from server.session.session import Session


@pytest.fixture
def session():
    s = Session(load_scenario("moving-obstacles"))
    yield s
    s.close()


def test_the_address_turns_presenter_mode_on_with_its_options():
    o = options("/?presenter=1&labels=2.5&zoom=20")
    assert o.on and o.labels == 2.5 and o.zoom == 8.0  # clamped to the slider's range
    o = options("/teach/AB12?key=k&presenter=true&labels=x")
    assert o.on and o.labels is None and o.zoom is None  # unreadable: ignored
    assert not options("/class/AB12?name=ann").on and not options(None).on


def test_the_camera_zooms_follows_and_stays_on_the_map(session):
    fr = session.frame()
    st = ViewState()
    assert camera_view(fr, st) == (50.0, 50.0, whole_span(fr))
    st.zoom, st.follow_vehicle = 4.0, True
    cx, cy, span = camera_view(fr, st)
    assert span == pytest.approx(whole_span(fr) / 4)
    # the vehicle at the start (3, 10) is near a corner: the view is kept on the map
    assert (cx, cy) == pytest.approx((0.625 * span, 0.5 * span))
    mid = dataclasses.replace(fr, runs=(dataclasses.replace(fr.main, x=40.0, y=60.0),
                                        *fr.runs[1:]))
    assert camera_view(mid, st)[:2] == (40.0, 60.0)  # inside: centred on it
    # inside one step: the vehicle's reach, widened to keep a broken obstacle in view
    st.show_candidates = True
    base = camera_view(mid, st)[2]
    st.focus = (40.0 + 20.0, 60.0)
    assert camera_view(mid, st)[2] == pytest.approx(max(base, 48.0))
    assert default_zoom(fr) == 1.0  # a 100 m map: the whole of it


def _h_disc(n, res, r, d_clip, apf_rho0=None):
    y, x = np.mgrid[0:n, 0:n] * res
    c = n * res / 2
    d = np.hypot(x - c, y - c) - r
    if apf_rho0 is not None:
        return np.where(d < apf_rho0, np.clip(d / apf_rho0, -1, 0.999), 1.0), d
    return np.minimum(d / d_clip, 1.0), d


def test_the_clip_line_lies_just_beyond_d_clip():
    res = 0.5
    h, d = _h_disc(201, res, 10.0, 12.0)  # MPC-FMCBF's h = min(d / d_clip, 1)
    line = render.clip_contour(h)
    assert line.any()
    assert d[line].min() >= 12.0 - 1e-9 and d[line].max() <= 12.0 + 2 * res * math.sqrt(2)
    h, d = _h_disc(201, res, 10.0, 12.0, apf_rho0=res)  # APF: h < 1 only within rho0
    line = render.clip_contour(h)
    assert line.any() and d[line].min() >= 0.0 and d[line].max() <= 3 * res
    assert not render.clip_contour(np.ones((20, 20))).any()  # no band, no line


class _Label:
    def __init__(self, text):
        self.text, self.position, self.visible = text, None, True

    def remove(self):
        pass


class _Scene:
    def __init__(self):
        self.labels = {}

    def add_label(self, name, text, **kw):
        self.labels[name] = _Label(text)
        return self.labels[name]

    def __getattr__(self, name):  # meshes and lines: a node that takes anything
        return lambda *a, **kw: _Label("")


def test_compare_labels_never_overlap_however_close_the_vehicles(session):
    session.runs.set_compare(["astar", "mpc-dc"])
    fr = session.frame()
    scene, state = _Scene(), ViewState()
    layer = RunsLayer(scene, state)
    for dy in (0.0, 0.8, 3.5, -1.6, -3.2):  # run j's vehicle dy * j metres above run 1's
        runs = tuple(dataclasses.replace(r, x=20.0, y=20.0 + dy * j)
                     for j, r in enumerate(fr.runs))
        layer.update(dataclasses.replace(fr, runs=runs))
        px = 1.0 / 8.0  # metres per pixel at the default camera on a 100 m map
        boxes = []
        for j, r in enumerate(runs):
            x, y, _ = scene.labels[f"/run{j}/label"].position
            boxes.append((x, y, x + CHAR_PX * px * (len(r.planner) + 3),
                          y + LABEL_PX * px))
        for a in range(len(boxes)):
            for b in range(a + 1, len(boxes)):
                A, B = boxes[a], boxes[b]
                overlap = A[0] < B[2] and B[0] < A[2] and A[1] < B[3] and B[1] < A[3]
                assert not overlap, (dy, a, b, boxes)


def test_presenter_mode_from_the_address_leaves_no_css_behind_when_turned_off(session):
    # viser calls the switch's handler for the tab's own assignment too, on its event
    # loop, while start() is still running on the tab's thread: both added the CSS and
    # one copy stayed after the user turned presenter mode off (notices kept off the map)
    import time
    import types

    import viser

    from server.live.presenter import CSS, Options, PresenterControls

    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        gui, added = srv.gui, []
        plain_add_html = gui.add_html

        def slow_add_html(content, **kw):
            time.sleep(0.3)  # the tab's thread is slow here: the loop's callback runs
            handle = plain_add_html(content, **kw)
            added.append(handle)
            return handle

        gui.add_html = slow_add_html
        view = types.SimpleNamespace(client=types.SimpleNamespace(gui=gui),
                                     state=ViewState())
        pc = PresenterControls(view)
        pc.section(session.frame())
        pc.start(Options(on=True, labels=2.0, zoom=3.0))
        time.sleep(0.5)  # the loop's callbacks have run
        assert view.state.presenter and view.state.label_scale == 2.0
        pc.on_cb.value = False  # the user's switch: viser runs the handler on its loop
        pc.apply(False)
        assert [h for h in added if h.content == CSS and not h._impl.removed] == []
        assert not view.state.presenter and not view.state.follow_vehicle
    finally:
        srv.stop()
