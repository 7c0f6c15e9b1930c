"""The compiled MPC kernel against the numpy reference: the same (u, r) at every step and
the same trajectory on every bundled scenario, bit-identical candidate scores, the
movers' clock, currents, and determinism."""

from dataclasses import replace

import numpy as np
import pytest

from planner.contract.scenario import bundled_names, load_scenario
from planner.planners.base import Observation
from planner.planners.mpc import MPCParams
from planner.sim.simulation import Simulation
from planner.vehicle.dynamics import rollout

pytest.importorskip("numba")


LARGE_NODES = 250_000  # beyond this (a 1,001 x 1,001 coast) the runs are cut at 200 steps


def _run(name, planner=None, kernel="numba", scenario=None, **params):
    sim = Simulation(scenario or load_scenario(name), planner=planner,
                     params={"kernel": kernel, **params})
    ny, nx = sim.planner.grid.shape
    cap = 200 if ny * nx > LARGE_NODES else None
    recs = []
    while not sim.done and (cap is None or len(recs) < cap):
        recs.append(sim.step())
    return sim, recs


def _tracked(name="moving-obstacles"):
    """A bundled world with the movers' velocities estimated (`sensing.track_movers`)."""
    sc = load_scenario(name)
    return sc.with_changes(sensing={**sc.sensing.model_dump(), "track_movers": True})


def _assert_same_runs(a, b):
    (sa, ra), (sb, rb) = a, b
    assert len(ra) == len(rb) and sa.status == sb.status
    assert ra, "no steps"
    for x, y in zip(ra, rb, strict=True):
        assert (x.decision.u, x.decision.r) == (y.decision.u, y.decision.r), x.k
        assert (x.x, x.y, x.heading) == (y.x, y.y, y.heading), x.k
        assert x.decision.fallback == y.decision.fallback, x.k
    assert sa.trajectory.to_dict() == sb.trajectory.to_dict()


@pytest.mark.parametrize("name", bundled_names(depth=False))  # the 2D kernel
def test_compiled_and_numpy_kernels_choose_the_same_on_every_bundled_scenario(name):
    _assert_same_runs(_run(name, kernel="numpy"), _run(name, kernel="numba"))


@pytest.mark.parametrize("planner", ["mpc-apfcbf", "mpc-dc"])
def test_compiled_kernel_matches_on_the_other_barriers_with_movers(planner):
    _assert_same_runs(_run("moving-obstacles", planner, "numpy"),
                      _run("moving-obstacles", planner, "numba"))


def _half_metre_hull():
    return load_scenario("moving-obstacles").with_changes(vehicle={"radius": 0.5})


def _rescue_worlds():
    from planner.worlds.generate import generate

    return {"narrow-waterway": (load_scenario("narrow-waterway"), "mpc-apfcbf", {}),
            # the previous fallback: there the rescue finds a candidate the grids missed
            "crossing-2": (generate("crossing", 2), "mpc-apfcbf",
                           {"fallback": "least-violation"}),
            "hull-0.5": (_half_metre_hull(), None, {})}


@pytest.mark.parametrize("world", ["narrow-waterway", "crossing-2", "hull-0.5"])
def test_compiled_and_numpy_kernels_choose_the_same_where_the_rescue_runs(world):
    """Worlds with steps where no coarse or fine candidate is feasible, so the rescue
    grid runs (iterations 3): both paths choose the same there too, and the rescue's
    choice is live on crossing 2 (the run with `rescue_samples: 0` chooses otherwise)."""
    sc, planner, kw = _rescue_worlds()[world]
    ref = _run("", planner, "numpy", scenario=sc, **kw)
    got = _run("", planner, "numba", scenario=sc, **kw)
    _assert_same_runs(ref, got)
    rescued = [r for r in got[1] if r.decision.iterations == 3]
    assert len(rescued) >= 9
    # a fallback is only ever taken after the rescue; without one it never ran
    assert all(r.decision.iterations == 3 for r in got[1] if r.decision.fallback)
    assert all(r.decision.fallback is None for r in got[1] if r.decision.iterations == 2)
    if world == "crossing-2":  # the rescue found a feasible candidate the grids missed
        assert any(r.decision.fallback is None for r in rescued)
    off = _run("", planner, "numba", scenario=sc, rescue_samples=0, **kw)
    assert not any(r.decision.iterations == 3 for r in off[1])
    if world == "crossing-2":  # there the rescue's choice is live (in the waterway the
        # grids' max-clearance choice is already the rescue's)
        assert [(r.decision.u, r.decision.r) for r in off[1]] != \
            [(r.decision.u, r.decision.r) for r in got[1]]


def test_rescue_candidate_scores_are_bit_identical():
    """At a cornered step of the 0.5 m hull (t = 50.4 s: nothing feasible) the whole
    search, rescue included, returns the same 731 candidates, scores and choice in
    the compiled kernel and in numpy."""
    sim = Simulation(_half_metre_hull(), params={"kernel": "numpy"})
    for _ in range(504):
        sim.step()
    s = sim.state
    obs = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                      list(sim.sonar.tracked), *sim.command)
    planner = sim.planner
    planner.update_fields(obs)
    box = planner.box(obs)
    ref, k_ref, fb_ref, it_ref = planner.evaluator("numpy").sampled(
        obs, box, planner.fields.at(obs.t, planner.params), planner.params)
    planner.params = replace(planner.params, kernel="numba")
    got, k, fb, it = planner.sampled(obs, box)
    assert (k, fb, it) == (k_ref, fb_ref, it_ref) and it == 3 and fb is not None
    assert got.u.shape == (81 + 25 + 625,)
    for f in ("u", "r", "X", "Y", "psi_end", "cost", "cbf_margin", "nr_margin"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)


def test_compiled_kernel_is_deterministic():
    _assert_same_runs(_run("moving-obstacles"), _run("moving-obstacles"))


def test_compiled_kernel_inflates_estimated_movers_as_numpy_does():
    """k_sigma > 0 with tracked movers: the compiled kernel applies the inflation (no
    fall-back to numpy) and both kernels choose the same (u, r) at every step."""
    sc = _tracked()
    ref, got = _run("", kernel="numpy", scenario=sc), _run("", kernel="numba", scenario=sc)
    _assert_same_runs(ref, got)
    sim = got[0]
    assert sim.status == "reached"
    # the inflation was live on the way: steps with an estimate's margin applied ...
    inflated = [rec for rec in got[1] if rec.tracked]
    assert len(inflated) > 50
    # ... and it changed what was chosen (the same world without it chooses otherwise)
    plain = _run("", kernel="numba", scenario=sc, k_sigma=0.0)
    assert [(r.decision.u, r.decision.r) for r in plain[1]] != \
        [(r.decision.u, r.decision.r) for r in got[1]]


def test_inflated_candidate_scores_are_bit_identical():
    sim = Simulation(_tracked(), params={"kernel": "numpy"})
    for _ in range(250):
        sim.step()
    s = sim.state
    obs = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                      sim.tracked_movers(), *sim.command)
    planner = sim.planner
    planner.update_fields(obs)
    mu = planner.mover_margins(obs.t)
    assert mu is not None and mu.max() > 0, "the check needs an inflated mover"
    u, r = planner.grid_candidates(planner.box(obs), 9)
    ref, got = _both_kernels(planner, obs, u, r)
    for f in ("X", "Y", "psi_end", "cost", "cbf_margin", "nr_margin"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    planner.params = replace(planner.params, k_sigma=0.0)
    assert not np.array_equal(_both_kernels(planner, obs, u, r)[1].cbf_margin,
                              ref.cbf_margin), "the inflation changed no margin"


def _both_kernels(planner, obs, u, r):
    """The numpy reference's and the compiled kernel's evaluation of the same candidates
    on the planner's fields at obs."""
    f = planner.fields.at(obs.t, planner.params)
    return tuple(planner.evaluator(k).evaluate(obs, u, r, f, planner.params)
                 for k in ("numpy", "numba"))


def _mid_run_observation(name, steps):
    sim = Simulation(load_scenario(name), params={"kernel": "numpy"})
    for _ in range(steps):
        sim.step()
    s = sim.state
    obs = Observation(sim.t, s.x, s.y, s.psi, s.u, s.r, sim.sonar.known,
                      list(sim.sonar.tracked), *sim.command)
    sim.planner.update_fields(obs)
    return sim.planner, obs


@pytest.mark.parametrize("horizon", [1, 7, 20, 150])
def test_candidate_scores_are_bit_identical(horizon):
    planner, obs = _mid_run_observation("moving-obstacles", 150)
    assert planner.barrier.movers, "the check needs tracked movers"
    planner.params = MPCParams(horizon=horizon)
    u, r = planner.grid_candidates(planner.box(obs), 9)
    ref, got = _both_kernels(planner, obs, u, r)
    for f in ("X", "Y", "psi_end", "cost", "cbf_margin", "nr_margin"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    assert (got.h0, got.tc0) == (ref.h0, ref.tc0)


def test_static_mover_clock_sees_movers_where_they_are_at_the_step_start():
    from planner.planners import _kernel

    planner, obs = _mid_run_observation("moving-obstacles", 150)
    u, r = planner.grid_candidates(planner.box(obs), 9)
    p = planner.params
    cfg = _kernel.config(obs.x, obs.y, obs.psi, dt=p.dt, horizon=p.horizon, grid=planner.world.grid,
                         t0=obs.t, mover_time_scale=0.0, Q=p.Q, Qp=p.Qp, R=p.R,
                         gamma=p.gamma, heading_weight=p.heading_weight)
    X, Y, _, _, cbf, _, _, _, _ = _kernel.evaluate(cfg, u, r, planner.barrier.h,
                                                planner.arrival.T,
                                                _kernel.pack_movers(planner.barrier.movers))
    H = planner.barrier.evaluate(X, Y, obs.t)  # every step at the start's time
    np.testing.assert_allclose(cbf, (H[:, 1:] - (1 - p.gamma) * H[:, :-1]).min(axis=1),
                               atol=1e-12)


def test_current_is_added_to_every_predicted_step():
    from planner.planners import _kernel

    planner, obs = _mid_run_observation("convergence", 50)
    u, r = planner.grid_candidates(planner.box(obs), 9)
    p = planner.params
    cur = (0.3, -0.2)
    cfg = _kernel.config(obs.x, obs.y, obs.psi, dt=p.dt, horizon=p.horizon, grid=planner.world.grid,
                         t0=obs.t, mover_time_scale=1.0, Q=p.Q, Qp=p.Qp, R=p.R,
                         gamma=p.gamma, heading_weight=p.heading_weight, current=cur)
    X, Y, *_ = _kernel.evaluate(cfg, u, r, planner.barrier.h, planner.arrival.T,
                                _kernel.pack_movers([]))
    X0, Y0, _ = rollout(obs.x, obs.y, obs.psi, u, r, p.dt, p.horizon)
    drift = p.dt * np.arange(p.horizon + 1)
    np.testing.assert_allclose(X, X0 + cur[0] * drift, atol=1e-9)
    np.testing.assert_allclose(Y, Y0 + cur[1] * drift, atol=1e-9)


def test_kernel_parameter_is_checked():
    with pytest.raises(ValueError, match="planner.params.kernel"):
        MPCParams(kernel="fortran")
