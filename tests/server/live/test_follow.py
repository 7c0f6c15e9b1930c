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

    def wants(self, prev):
        return False, False, False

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


def test_a_follower_of_a_3d_world_draws_it_in_3d(tmp_path):
    """A follow link to a tab on a 3D world (seamount) gets the 3D view's layers (the
    seabed mesh sent over its websocket) and draws every tick without a render error;
    the tab's world changing to a 2D one rebuilds the 2D layers."""
    from fastapi.testclient import TestClient

    from server.live.app import Live, build_app
    from server.live.follow import Follower
    from tests.helpers.live_ws import Tab, until
    from tests.helpers.rest import test_settings

    live = Live(load_scenario("seamount"), "127.0.0.1", 0, rest_url="http://127.0.0.1:8000")
    with TestClient(build_app(live, test_settings(tmp_path))):
        origin = "http://127.0.0.1:8000"
        teacher = Tab(live.server.port, origin)
        follower_tab = None
        try:
            view = until(lambda: next(iter(live.server.views.values()), None), "the tab")
            session = view.session
            follower_tab = Tab(live.server.port, origin, path=f"/follow/{session.id}")
            f = until(lambda: next((v for v in live.server.views.values()
                                    if isinstance(v, Follower)), None), "the follower")
            for _ in range(5):
                session.runs.step_once()
            until(lambda: f.tick_count >= 5, "five follower ticks")
            errs = [t[t.find(b"Render error"):][:200] for t in follower_tab.texts()
                    if b"Render error" in t]
            assert f.is_3d and not errs, errs
            assert follower_tab.saw("MeshMessage")  # the seabed, the solids
            session.world.load_bundled("convergence")
            until(lambda: not f.is_3d, "the 2D layers again")
            ticks = f.tick_count
            until(lambda: f.tick_count >= ticks + 3, "three more ticks")
            assert not follower_tab.saw("Render error")
        finally:
            teacher.close()
            if follower_tab is not None:
                follower_tab.close()
