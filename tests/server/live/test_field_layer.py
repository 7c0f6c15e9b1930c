"""The field layer's kinds (barrier h, arrival time t_c, none): each has its own tiles,
shown one kind at a time; a switch shows the chosen kind's tiles at once and, paused,
its current image with nothing to send (drawn hidden beforehand)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from server.live import render
from server.live.layers import FieldKind, ViewState
from server.live.layers import field as field_mod
from server.live.layers.field import FieldLayer
from server.session.session import Session


class _Node:
    def __init__(self, name, image, **kw):
        self.name, self.image, self.visible = name, image, kw.get("visible", True)

    def on_drag(self, _button):
        return lambda fn: fn

    def remove(self):
        pass


class _Scene:
    def __init__(self):
        self.nodes: list[_Node] = []

    def add_image(self, name, image, **kw):
        self.nodes.append(_Node(name, image, **kw))
        return self.nodes[-1]


def _expected(fr, layer, kind):
    """The ground image of `kind` as the layer's helpers make it from the frame."""
    occ = render.pool(fr.occ, 1, "any")
    known = render.pool(fr.field.known, 1, "any")
    seen = render.pool(layer._seen, 1, "any")
    vals = {FieldKind.BARRIER: fr.field.barrier, FieldKind.ARRIVAL: fr.field.arrival_time,
            FieldKind.NONE: None}[kind]
    vr = None if vals is None else render.field_range(
        "h" if kind is FieldKind.BARRIER else "t_c", vals)
    contour = render.clip_contour(fr.field.barrier) if kind is FieldKind.BARRIER else None
    return render.ground_image(occ, known, seen, vals, vr, contour)


def _shown(scene):
    vis = [n for n in scene.nodes if n.visible]
    assert len(vis) == 1  # a 100 m map: one tile a kind, one kind shown
    return vis[0]


@pytest.fixture
def session():
    s = Session(load_scenario("moving-obstacles"))  # local sensing, 201 x 201 nodes
    yield s
    s.close()


def test_a_switch_shows_the_kinds_tiles_and_paused_sends_nothing(session, monkeypatch):
    monkeypatch.setattr(field_mod, "PREFETCH_IDLE_S", 0.0)
    s, scene, state = session, _Scene(), ViewState()
    legends = []
    layer = FieldLayer(scene, state, None, lambda kind, vr: legends.append((kind, vr)))
    for _ in range(3):
        s.runs.step_once()

    def frame():
        return s.frame(field=True, arrival=layer.wants_arrival(s.frame()))

    fr = frame()
    assert layer.update(fr)
    assert _shown(scene).name == "/ground/barrier"
    assert np.array_equal(_shown(scene).image, _expected(fr, layer, FieldKind.BARRIER))
    assert legends[-1][0] is FieldKind.BARRIER
    # paused and current: the hidden kinds are drawn, one an update (t_c completed for it)
    assert layer.wants_arrival(fr) and not layer.wants_arrival(
        dataclasses.replace(fr, playing=True))
    for _ in range(2):
        assert not layer.update(frame())  # nothing on the map changed
    assert layer.tiles_prefetched == 2 and layer.tiles_sent == 1
    assert not layer.wants_field(s.frame())  # every kind current
    for kind in (FieldKind.ARRIVAL, FieldKind.NONE, FieldKind.BARRIER):
        state.field = kind
        state.changed()
        fr = s.frame()  # no fields: none are needed
        assert not layer.wants_field(fr)
        assert layer.update(fr)  # the kind's tiles shown at once
        assert _shown(scene).name == f"/ground/{kind.name.lower()}"
        assert np.array_equal(_shown(scene).image,
                              _expected(frame(), layer, kind))  # and current
        assert legends[-1][0] is kind
    assert layer.tiles_sent == 1  # no image sent for the three switches
    # the world moves on: the shown kind is redrawn; a switch shows the other kind as it
    # was, then brings it up to date
    s.runs.step_once()
    fr = frame()
    assert layer.update(fr) and layer.tiles_sent == 2
    state.field = FieldKind.ARRIVAL
    state.changed()
    assert layer.wants_field(s.frame()) and layer.wants_arrival(s.frame())
    arrival = next(n for n in scene.nodes if n.name == "/ground/arrival")
    old = arrival.image.copy()
    assert layer.update(s.frame()) and _shown(scene) is arrival  # shown as it was
    assert np.array_equal(arrival.image, old)
    fr = frame()
    assert layer.update(fr) and layer.tiles_sent == 3
    assert not np.array_equal(arrival.image, old)
    assert np.array_equal(_shown(scene).image, _expected(fr, layer, FieldKind.ARRIVAL))


def test_followers_layers_share_one_ground_image_a_frame_and_draw_what_their_own_would(
        session):
    """A follow hub's followers draw the same frames: with the hub's memo the first layer
    computes each frame's ground image and the others take it (one computation a frame,
    however many followers), and every follower's map shows the image its own layer would
    have computed; a new frame is computed afresh."""
    from server.live.layers.field import ImageMemo

    s, memo = session, ImageMemo()
    scenes = [_Scene() for _ in range(3)]
    shared = [(sc, FieldLayer(sc, ViewState(), None, lambda k, vr: None, memo=memo))
              for sc in scenes]
    alone_scene = _Scene()
    alone = FieldLayer(alone_scene, ViewState(), None, lambda k, vr: None)
    for n in range(1, 3):
        s.runs.step_once()
        fr = s.frame(field=True)
        for _, layer in shared:
            layer._time = 0.0  # past the rate limit
            assert layer.update(fr)
        alone._time = 0.0
        assert alone.update(fr)
        assert memo.misses == n and memo.hits == 2 * n  # one image a frame for three
        for sc, _ in shared:
            assert np.array_equal(_shown(sc).image, _shown(alone_scene).image)
        assert np.array_equal(_shown(alone_scene).image,
                              _expected(fr, alone, FieldKind.BARRIER))
