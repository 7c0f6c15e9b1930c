"""The MPC-FMCBF step: constraints of every returned solution, solver agreement,
the paper's Lyapunov claim, the deadlock cure and the fallback."""

import numpy as np
import pytest

from planner.contract.scenario import load_scenario, parse_scenario
from planner.planners._casadi_solver import CasadiSolver
from planner.planners.base import Observation
from planner.planners.mpc import FEAS_TOL
from planner.sim.simulation import Simulation
from tests.helpers.worlds import open_map


def _independent_check(sim, rec, prev):
    """Recompute the constraints of a returned solution from its predicted poses."""
    pl = sim.planner
    p = pl.params
    pred = rec.decision.predicted
    t = rec.t + p.dt * np.arange(p.horizon + 1)
    h = pl.barrier.evaluate(pred[:, 0], pred[:, 1], t)
    cbf = h[1:] - (1 - p.gamma) * h[:-1]
    tc = pl.t_c(pred[:, 0], pred[:, 1])
    u, r = rec.decision.u, rec.decision.r
    assert 0 <= u <= p.u_max + 1e-12 and abs(r) <= p.r_max + 1e-12
    assert p.du_min - 1e-9 <= u - prev[0] <= p.du_max + 1e-9
    assert abs(r - prev[1]) <= p.dr_max + 1e-9
    return cbf.min(), tc[0] - tc[-1]


@pytest.mark.parametrize("name", ["narrow-waterway", "moving-obstacles"])
def test_every_returned_solution_meets_the_cbf_and_no_reversing(name):
    sim = Simulation(load_scenario(name))
    prev = (0.0, 0.0)
    checked = 0
    while not sim.done and sim.t < 60:
        rec = sim.step()
        cbf, nr = _independent_check(sim, rec, prev)
        prev = (rec.decision.u, rec.decision.r)
        if rec.decision.fallback is None:
            assert cbf >= -FEAS_TOL, (rec.k, cbf)
            assert nr >= -FEAS_TOL, (rec.k, nr)
            checked += 1
        else:
            assert rec.decision.solver_status == "infeasible"
    assert checked > 400


def test_t_c_strictly_decreases_every_step_on_convergence(bundled_runs):
    res = bundled_runs["convergence"]
    assert res.metrics.reached
    tc = np.array([r.decision.t_c for r in res.records])
    assert (np.diff(tc) < 0).all()
    # near-straight: within 2 % of the straight line start -> goal (minus tolerance)
    assert res.metrics.path_length <= 1.02 * (np.hypot(46, 41) - 1.0)


def _states(name, every=40):
    sim = Simulation(load_scenario(name))
    recs = []
    while not sim.done:
        recs.append(sim.step())
    out = []
    for r in recs[::every]:
        prev = (recs[r.k - 1].decision.u, recs[r.k - 1].decision.r) if r.k else (0.0, 0.0)
        out.append(Observation(r.t, r.x, r.y, r.heading, r.u, r.r, sim.sonar.known, [], *prev))
    return sim.planner, out


@pytest.mark.parametrize("name", ["coastal", "convergence"])
def test_casadi_and_sampled_solvers_agree(name):
    planner, states = _states(name)
    nlp = CasadiSolver(planner)
    compared = 0
    for obs in states:
        box = planner.box(obs)
        ev, k, fb, _ = planner.sampled(obs, box)
        evc, kc, fbc, status, _ = nlp.solve(obs, box)
        assert fb is None and fbc is None
        assert evc.feasible(True)[kc]
        if ev.tc0 > 10:  # near the goal both costs are tiny and relative errors meaningless
            assert evc.cost[kc] == pytest.approx(ev.cost[k], rel=2e-3)
            compared += 1
    assert compared >= 5
    assert nlp.builds == 1  # the NLP is built once per field, not per step


def test_casadi_solver_runs_a_whole_scenario():
    sim = Simulation(load_scenario("coastal"), params={"solver": "casadi"})
    res = sim.run()
    assert res.metrics.reached and not res.metrics.collided
    assert all(r.decision.solver == "casadi" for r in res.records)


def _longest_stop(res, below=0.05):
    u = np.array(res.trajectory.u)
    best = cur = 0
    for slow in u < below:
        cur = cur + 1 if slow else 0
        best = max(best, cur)
    return best * 0.1


def test_paper_formulation_deadlocks_and_the_heading_cure_removes_it():
    sc = load_scenario("narrow-waterway")
    paper = Simulation(sc, params={"heading_weight": 0.0})
    while not paper.done and paper.t < 150:
        paper.step()
    cured = Simulation(sc).run()
    assert cured.metrics.reached
    # the paper's setting stops in front of the third wall once the sonar reveals its
    # far end (method page, section 7) and is still stopped there 60 s later
    assert _longest_stop(paper.result()) > 60
    assert _longest_stop(cured) < 5


def test_no_feasible_action_gives_a_safe_fallback_and_says_so():
    # heading straight at a wall at full speed: it cannot stop within the band
    d = _wall_step()
    c = d.candidates
    assert not any(c["cbf_ok"]) and d.solver_status == "infeasible"
    # max-clearance: the rollout whose lowest predicted h is highest
    assert d.fallback == "max-clearance"
    h_min = np.array(c["h_min"])
    assert h_min[c["chosen"]] == h_min.max() and abs(d.r) > 0  # turns toward larger h
    assert d.iterations == 3  # the rescue searched the whole box again, found nothing
    # the previous fallback: the highest CBF margin, here braking as hard as allowed
    old = _wall_step(fallback="least-violation")
    assert old.fallback == "least-violation" and old.u == pytest.approx(1.8)
    margins = np.array(old.candidates["cbf_margin"])
    assert margins[old.candidates["chosen"]] == margins.max() and abs(old.r) > 0
    sim = Simulation(parse_scenario(open_map(
        obstacles=[{"kind": "polygon", "points": [[20, 0], [22, 0], [22, 40], [20, 40]]}],
        start={"x": 18.6, "y": 20.0, "heading": 0.0}, goal={"x": 35, "y": 20},
        planner={"name": "mpc-fmcbf", "params": {"d_clip": 3.0}})))
    sim.state.u = 2.0
    sim.command = (2.0, 0.0)
    sim.step()
    assert sim.result().metrics.infeasible_steps == 1


@pytest.mark.parametrize("value", ["keep-out", "", 1])
def test_fallback_is_checked(value):
    from planner.planners.mpc import MPCParams

    with pytest.raises(ValueError, match="planner.params.fallback"):
        MPCParams(fallback=value)


def _wall_step(u0=2.0, x0=18.6, **params):
    sc = parse_scenario(open_map(
        obstacles=[{"kind": "polygon", "points": [[20, 0], [22, 0], [22, 40], [20, 40]]}],
        start={"x": x0, "y": 20.0, "heading": 0.0}, goal={"x": 35, "y": 20},
        planner={"name": "mpc-fmcbf", "params": {"d_clip": 3.0, "record_candidates": True,
                                                 **params}}))
    sim = Simulation(sc)
    sim.state.u = u0
    sim.command = (u0, 0.0)
    return sim.step().decision


def test_the_rescue_runs_only_when_no_candidate_is_feasible_and_is_recorded():
    """No feasible candidate: the 9 x 9 and 5 x 5 grids are followed by the rescue's
    25 x 25 grid of the whole box, all recorded; `rescue_samples: 0` stops after the
    refinement. A feasible step never runs it."""
    d = _wall_step(fallback="least-violation")
    c = d.candidates
    assert d.iterations == 3 and len(c["u"]) == 81 + 25 + 625
    rescue_u, rescue_r = np.array(c["u"][106:]), np.array(c["r"][106:])
    assert (rescue_u.min(), rescue_u.max()) == (pytest.approx(1.8), pytest.approx(2.0))
    assert (rescue_r.min(), rescue_r.max()) == (pytest.approx(-0.15), pytest.approx(0.15))
    assert len(set(rescue_u.round(9))) == 25 and len(set(rescue_r.round(9))) == 25
    assert not any(ok for ok in c["cbf_ok"])
    margins = np.array(c["cbf_margin"])
    assert margins[c["chosen"]] == margins.max()  # least violation over all 731
    off = _wall_step(rescue_samples=0, fallback="least-violation")
    assert off.iterations == 2 and len(off.candidates["u"]) == 106
    assert off.fallback == "least-violation"
    assert margins.max() >= max(off.candidates["cbf_margin"])
    sim = Simulation(load_scenario("narrow-waterway"), params={"record_candidates": True})
    first = sim.step().decision
    assert first.fallback is None and first.iterations == 2
    assert len(first.candidates["u"]) == 106


@pytest.mark.parametrize("value", [-1, 1, 2, 102, 2.5])
def test_rescue_samples_is_checked(value):
    from planner.planners.mpc import MPCParams

    with pytest.raises(ValueError, match="planner.params.rescue_samples"):
        MPCParams(rescue_samples=value)


def test_record_candidates_exposes_the_rollouts():
    sim = Simulation(load_scenario("narrow-waterway"), params={"record_candidates": True})
    rec = sim.step()
    cand = rec.decision.candidates
    n = len(cand["u"])
    assert n >= 81 and len(cand["x"]) == n and len(cand["x"][0]) == 21
    assert cand["cbf_ok"][cand["chosen"]]
