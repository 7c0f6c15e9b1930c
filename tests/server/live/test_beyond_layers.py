"""The live view's beyond-the-paper parts without a browser: the World tab's edits
(current, noise, tracking, hull) as undoable world edits, the frame fields they need
(the current's lattice, the last scan's echoes, the evidence map, the tracks beside the
truth) and the layers sending only what changed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.contract.scenario import ScenarioError, parse_scenario
from planner.sim.simulation import Simulation
from server.api.bundled import bundled
from server.live.layers.current import CurrentLayer, arrows, beyond_layers
from server.live.layers.detections import evidence_rgba
from server.live.layers.overlays import Overlays
from server.live.layers.tracks import ellipse_points
from server.session import world_edit as we
from server.session.frame import current_lattice
from server.session.session import Session

MODERATE = {"range_sigma": 0.2, "bearing_sigma": 0.01, "miss_rate": 0.05,
            "false_rate": 0.001}


def _world(**sensing):
    d = bundled("moving-obstacles").model_dump(mode="json")
    d["sensing"].update(sensing)
    return parse_scenario(d)


class _Handle:
    def __init__(self, scene, name):
        object.__setattr__(self, "scene", scene)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "visible", True)

    def __setattr__(self, key, value):
        self.scene.sent += 1
        object.__setattr__(self, key, value)

    def remove(self):
        self.scene.sent += 1


class _Scene:
    """Counts what a layer sends (node adds, property updates, removals)."""

    def __init__(self):
        self.sent = 0

    def __getattr__(self, name):
        if not name.startswith("add_"):
            raise AttributeError(name)

        def add(node, *a, visible=True, **kw):
            self.sent += 1
            h = _Handle(self, node)
            object.__setattr__(h, "visible", visible)
            return h
        return add


class _Controls:
    def __init__(self):
        self.overlays = Overlays()
        self.legend = ""

    def current_legend(self, text):
        self.legend = text


def test_the_current_slider_sets_a_uniform_current_across_the_route():
    sc = bundled("moving-obstacles")
    out = we.set_current(sc, 0.3)
    v = out.environment.current.velocity
    route = (sc.goal.x - sc.start.x, sc.goal.y - sc.start.y)
    assert math.hypot(*v) == pytest.approx(0.3)
    assert v[0] * route[0] + v[1] * route[1] == pytest.approx(0.0, abs=1e-6)
    # to the right of the route: the cross product route x v is negative
    assert route[0] * v[1] - route[1] * v[0] < 0
    back = we.set_current(out, 0.3, "against the route")
    assert back.environment.current.velocity[0] * route[0] < 0
    assert we.set_current(out, 0.0).environment.current is None
    with pytest.raises(ScenarioError, match="environment.current"):
        we.set_current(sc, -0.1)


def test_a_vortex_keeps_its_shape_scaled_to_the_chosen_peak_speed():
    sc = we.edit(bundled("moving-obstacles"), environment={"current": {
        "kind": "vortex", "center": [50, 50], "circulation": -30.0, "core_radius": 10.0}})
    out = we.set_current(sc, 0.2)
    c = out.environment.current
    assert c.kind == "vortex" and c.circulation < 0
    assert we.current_speed(out) == pytest.approx(0.2)


def test_noise_and_tracking_edits_and_bad_values_name_the_field():
    sc = bundled("moving-obstacles")
    presets = we.noise_presets()
    out = we.set_noise(sc, presets["moderate"])
    assert out.sensing.noise.model_dump() == MODERATE  # the robustness study's level
    assert we.set_noise(out, None).sensing.noise is None
    assert we.set_track_movers(sc, True).sensing.track_movers
    with pytest.raises(ScenarioError, match="sensing.noise.miss_rate"):
        we.set_noise(sc, {"miss_rate": 1.5})
    with pytest.raises(ScenarioError, match="vehicle.radius"):
        we.set_hull(sc, -1.0)


def test_a_hull_overlapping_an_obstacle_at_the_start_is_refused_and_nothing_changes():
    s = Session(bundled("moving-obstacles"))
    st = s.world.scenario.start
    s.world.edit(we.add_obstacle, {"kind": "circle", "center": [st.x + 4.0, st.y], "radius": 1.0})
    before = s.frame().world_version
    with pytest.raises(ScenarioError, match="hull"):
        s.world.edit(we.set_hull, 3.5)
    assert s.frame().world_version == before and s.world.scenario.vehicle.radius == 0


def test_world_tab_edits_are_undoable_and_a_running_world_takes_them():
    s = Session(bundled("moving-obstacles"))
    for _ in range(3):
        s.runs.step_once()
    s.world.edit(we.set_current, 0.4)
    s.world.edit(we.set_hull, 0.5)
    assert s.runs.main.sim.current is not None and s.runs.main.sim.k == 3  # kept its state
    assert s.runs.main.sim.world.hull == 0.5
    s.world.undo()
    assert s.world.scenario.vehicle.radius == 0 and s.world.scenario.environment.current is not None
    s.world.undo()
    assert s.world.scenario.environment.current is None


def test_current_lattice_samples_the_world_current():
    sc = bundled("moving-obstacles")
    assert current_lattice(sc) is None
    lat = current_lattice(we.set_current(sc, 0.3))
    assert lat.shape == (144, 4)
    assert np.allclose(np.hypot(lat[:, 2], lat[:, 3]), 0.3)
    assert (lat[:, 0] > 0).all() and (lat[:, 0] < sc.map.width).all()


def test_arrows_are_drawn_longer_for_a_faster_current():
    lat = np.array([[10.0, 10.0, 0.3, 0.0]])
    slow, s1 = arrows(lat, 8.0)
    fast, s2 = arrows(lat * [1, 1, 3, 3], 8.0)
    assert s1 == s2 == 1.0  # one lattice step is 1 m/s for both
    length = lambda seg: np.ptp(seg[0, :, 0])  # noqa: E731 (the shaft along x)
    assert length(fast) == pytest.approx(3 * length(slow))


def test_noisy_scans_reach_the_frame_and_reading_it_changes_no_trajectory():
    sc = _world(mode="local", noise=MODERATE, track_movers=True)
    s = Session(sc)
    scans, last = set(), None
    for _ in range(120):
        s.runs.step_once()
        sf = s.frame().main.sensing
        scans.add(sf.scan)
        if last is not None and sf.scan == last.scan:
            assert sf.evidence is last.evidence  # no copy between scans
        last = sf
    assert len(scans) >= 11  # one a second of simulated time (12 s)
    assert len(sf.echoes) > 50
    assert sf.evidence.shape == sc.map.shape and (sf.evidence > sf.threshold).any()
    assert sf.tracks, "a mover came within range"
    for t in sf.tracks:
        assert math.dist((t.x, t.y), (t.true_x, t.true_y)) < 1.0
        assert np.all(np.linalg.eigvalsh(t.cov) > 0)
        assert t.horizon_s == pytest.approx(2.0)  # the MPC's 20 steps of 0.1 s
        # the uncertainty grows over the horizon: the margin the barrier is inflated by
        assert np.linalg.eigvalsh(t.cov_horizon).max() > np.linalg.eigvalsh(t.cov).max()
    sim = Simulation(sc)
    for _ in range(120):
        sim.step()
    assert np.array_equal(sim.trajectory.x, s.runs.main.sim.trajectory.x)


def test_evidence_image_is_clear_on_free_water_and_strong_above_the_threshold():
    lo = np.array([[-2.0, 0.0, 0.85, 3.5]])
    img = evidence_rgba(lo, 1.0)
    assert img[0, :, 3].tolist() == [0, 0, 90, 200]


def test_ellipse_has_the_k_sigma_axes_of_the_covariance():
    pts = ellipse_points(5.0, 5.0, np.diag([4.0, 1.0]), 2.0)
    d = np.hypot(pts[:, 0] - 5.0, pts[:, 1] - 5.0)
    assert d.max() == pytest.approx(4.0) and d.min() == pytest.approx(2.0, rel=1e-2)


def test_layers_default_on_with_their_feature_and_send_nothing_when_nothing_changed():
    sc = _world(mode="local", noise=MODERATE, track_movers=True)
    s = Session(we.set_hull(we.set_current(sc, 0.3), 0.5))
    scene, ctl = _Scene(), _Controls()
    layers = beyond_layers(scene, ctl)
    for _ in range(100):  # 10 s: mover 6 within the sonar's range, a track
        s.runs.step_once()
    fr = s.frame()
    assert fr.main.sensing.tracks
    assert all(ctl.overlays.shown(n, fr.scenario) for n in
               ("current", "detections", "evidence", "tracks", "hull"))
    sent = [layer.update(fr) for layer in layers]
    assert all(sent), sent
    assert "0.30 m/s" in ctl.legend
    n = scene.sent
    for layer in layers:
        layer.update(fr)
    assert scene.sent == n  # the same frame again: nothing sent
    ctl.overlays.choose("current", False, fr.scenario)
    assert layers[0].update(fr) and not layers[0]._node.visible
    plain = Session(bundled("moving-obstacles")).frame()
    ov = Overlays()
    assert not any(ov.shown(n, plain.scenario) for n in
                   ("current", "detections", "evidence", "tracks", "hull"))


def test_a_world_that_gains_a_feature_shows_its_layer_again():
    ov = Overlays()
    plain = bundled("moving-obstacles")
    with_current = we.set_current(plain, 0.2)
    assert ov.shown("current", with_current)
    ov.choose("current", False, with_current)
    assert not ov.shown("current", with_current)
    assert not ov.shown("current", plain)  # the feature went: back to the default
    assert ov.shown("current", with_current)  # and came back: on
    layer = CurrentLayer(_Scene(), ov)
    assert layer.update(Session(with_current).frame())
