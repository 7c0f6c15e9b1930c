"""Tracked movers (`sensing.track_movers`): velocities estimated by a Kalman filter per
track, the barrier inflated by the predicted position uncertainty (`k_sigma`)."""

import numpy as np
import pytest

from planner.contract.scenario import parse_scenario
from planner.planners.base import Observation
from planner.planners.mpc import FMCBFPlanner, MPCParams
from planner.sensing.sonar import Sonar
from planner.sensing.tracking import MoverTracker
from planner.sim.simulation import Simulation, World
from tests.helpers.worlds import open_map

VELOCITY = (-0.4, 0.3)


def crossing(seed=0, noise=None, **changes):
    sensing = {"mode": "local", "track_movers": True}
    if noise is not None:
        sensing["noise"] = noise
    base = dict(
        map={"width": 100.0, "height": 60.0, "resolution": 0.5},
        start={"x": 10.0, "y": 30.0, "heading": 0.0},
        goal={"x": 90.0, "y": 30.0, "tolerance": 1.0},
        obstacles=[{"kind": "circle", "center": [60, 10], "radius": 2.0,
                    "velocity": list(VELOCITY)}],
        sensing=sensing, simulation={"seed": seed, "max_time": 120.0})
    return parse_scenario(open_map(**{**base, **changes}))


def error_five_seconds_after_entering_range(seed, noise):
    """A vehicle held at its start; the mover enters the 30 m sonar range at t = 46.5 s."""
    sc = crossing(seed, noise)
    w = World.build(sc)
    sonar = Sonar(w.cspace, w.cspace_movers, "local", 30.0, 1.0, sc.sensing.noise, seed)
    tracker = MoverTracker({m.index: m for m in w.cspace_movers})
    entered = None
    for k in range(1000):
        t = 0.1 * k
        if entered is None and w.movers[0].signed_distance(10.0, 30.0, t) <= 30.0:
            entered = t
        tracker.update(t, sonar.detect_movers(10.0, 30.0, t))
        tracker.tracks()
        if entered is not None and t >= entered + 5.0 - 1e-9:
            (err,) = tracker.velocity_errors({0: VELOCITY})
            return entered, err
    raise AssertionError("the mover never came into range")


def test_velocity_error_under_5_cm_per_s_5_s_after_entering_range():
    noise = {"range_sigma": 0.2}
    entered, err = error_five_seconds_after_entering_range(0, noise)
    assert entered == pytest.approx(46.5)
    assert err < 0.05
    # over 20 seeds (measured: median 0.012 m/s, 19 of 20 under 0.05 m/s)
    errs = np.array([error_five_seconds_after_entering_range(s, noise)[1] for s in range(20)])
    assert np.median(errs) < 0.025 and (errs < 0.05).sum() >= 18, errs


def test_position_uncertainty_grows_over_the_horizon_and_inflates_the_barrier():
    sc = crossing(0, {"range_sigma": 0.2, "bearing_sigma": 0.01},
                  start={"x": 52.0, "y": 16.0, "heading": 0.0})
    sim = Simulation(sc)
    for _ in range(5):
        sim.step()
    (track,) = sim.tracked_movers()
    sig = track.estimate.position_sigma(np.array([0.0, 1.0, 2.0]))
    assert 0 < sig[0] < sig[1] < sig[2]
    s = sim.state
    obs = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known, sim.tracked_movers())
    u, r = np.array([0.0]), np.array([0.0])
    h = {}
    for k in (0.0, 2.0):
        planner = FMCBFPlanner(MPCParams(k_sigma=k), sim.planner.world)
        planner.update_fields(obs)
        h[k] = planner.evaluate(obs, u, r).h0
    assert 0 < h[2.0] < h[0.0] < 1  # near the track the margin lowers h
    far = Observation(sim.t, 10.0, 50.0, 0.0, 0.0, 0.0, sim.sonar.known, sim.tracked_movers())
    planner.update_fields(far)
    assert planner.evaluate(far, u, r).h0 == 1.0  # beyond the band h stays 1


def test_velocities_are_not_given_to_the_planner():
    sim = Simulation(crossing(0, {"range_sigma": 0.2}, start={"x": 45.0, "y": 30.0,
                                                             "heading": 0.0}))
    sim.step()
    (track,) = sim.tracked_movers()
    assert track.velocity == (0.0, 0.0)  # one detection: no velocity yet
    for _ in range(30):
        sim.step()
    (track,) = sim.tracked_movers()
    assert track.velocity != VELOCITY
    assert np.hypot(track.velocity[0] - VELOCITY[0], track.velocity[1] - VELOCITY[1]) < 0.2


def test_a_run_with_tracked_movers_reports_the_velocity_error():
    m = Simulation(crossing(0, {"range_sigma": 0.2, "bearing_sigma": 0.01})).run().metrics
    assert m.reached and not m.collided, m
    assert set(m.mover_velocity_error) == {"median", "max"}
    assert m.mover_velocity_error["median"] < 0.05
    plain = Simulation(crossing(0).with_changes(sensing={"mode": "local"})).run().metrics
    assert plain.mover_velocity_error is None


def test_the_margin_follows_the_filter_now_not_the_age_of_the_published_outline():
    """A track observed every step keeps its k_sigma margin at what its current
    covariance says (2 sigma of 2 s of white-noise acceleration: 0.17 m at the horizon)
    plus how far the standing outline may be from the estimate (under the publish
    thresholds, 0.1 m + 0.02 m/s x 2 s), however long the outline stands. It once grew
    as (time since the outline was published)^3, to 0.9 d_clip, walling off the exactly
    tracked movers."""
    sim = Simulation(crossing(0, start={"x": 45.0, "y": 30.0, "heading": 0.0}))
    horizon, versions = [], set()
    while not sim.done and sim.t < 30.0:
        t = sim.step().t  # the planner's step time
        mu = sim.planner.mover_margins(t)
        if mu is not None:
            horizon.append(float(mu[0, -1] * sim.planner.barrier.d_clip))
            (track,) = sim.tracked_movers()
            versions.add(track.estimate.version)
            (est,) = [e for e in sim.planner.fields.estimates if e is not None]
            assert est.t == pytest.approx(t) and est.version == track.estimate.version
    assert len(horizon) > 150 and max(horizon[50:]) < 0.17 + 0.14, max(horizon[50:])
    assert len(versions) < len(horizon) / 5  # the outline stood; only its covariance moved
