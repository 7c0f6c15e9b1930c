"""Followers are drawn from one simulation: a hub takes one frame of the followed
session per tick, however many followers it has, and gives each the same frame with the
presenter's layer choices."""

from __future__ import annotations

import types

from planner.contract.scenario import load_scenario
from server.live.follow import FollowHub
from server.live.layers import FieldKind, ViewState
from server.session.session import Session


class FakeFollower:
    """What a hub asks of a follower (its layers' wishes, mirroring, drawing)."""

    closed = False

    def __init__(self):
        never = types.SimpleNamespace(wants_field=lambda fr: False,
                                      wants_arrival=lambda: False,
                                      wants_candidates=lambda fr: False)
        self.field_layer = self.cand_layer = never
        self.frames, self.state = [], ViewState()

    def mirror(self, presenter):
        if presenter is not None:
            self.state.field = presenter.state.field

    def render(self, fr, label, camera, now):
        self.frames.append(fr)

    def say(self, text):
        raise AssertionError(text)


def test_one_frame_a_tick_for_every_follower():
    s = Session(load_scenario("convergence"))
    try:
        presenter = types.SimpleNamespace(session=s, owns_session=True,
                                          state=ViewState(field=FieldKind.ARRIVAL),
                                          client=types.SimpleNamespace(camera=types.
                                                                       SimpleNamespace(
                                              position=(50, 49.9, 300), look_at=(50, 50, 0),
                                              fov=0.28)))
        live = types.SimpleNamespace(views={0: presenter}, fps=12.5)
        hub = FollowHub(live, "session/x", lambda: s, "tab x")
        followers = [FakeFollower() for _ in range(5)]
        for k in range(3):
            s.runs.step_once()
            hub._tick(followers, float(k))
        assert hub.frames_taken == 3  # not 15: one Session.frame() per tick
        for f in followers:
            assert [fr.main.k for fr in f.frames] == [1, 2, 3]
            assert f.frames[0] is followers[0].frames[0]  # the very same frame
            assert f.state.field is FieldKind.ARRIVAL  # the presenter's layer
    finally:
        s.close()
