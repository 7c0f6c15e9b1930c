"""Incremental fields against the full recompute over every scan of every bundled
scenario: h within 1 % of d_clip (h is d / d_clip, so 0.01 in h), the same d_clip;
T_C within 0.5 % of the full arrival_time() at every reachable node, the same nodes
unreachable."""

import numpy as np
import pytest

from planner.contract.scenario import bundled_names, load_scenario
from planner.fields.arrival_time import arrival_time, finish_arrival
from planner.fields.barrier import fmm_static_barrier
from planner.fields.incremental import IncrementalBarrier
from planner.sim.simulation import Simulation
from planner.world.grid import seed_phi


@pytest.mark.parametrize("name", bundled_names(depth=False))  # the 2D fields
def test_incremental_barrier_equals_the_full_recompute_over_every_scan(name):
    sc = load_scenario(name)
    sim = Simulation(sc)
    pl = sim.planner
    assert pl.params.incremental_fields
    compared, windowed = 0, 0
    ny, nx = pl.grid.shape
    cap = 200 if ny * nx > 250_000 else None  # a 1,001 x 1,001 coast: its first 200 steps
    while not sim.done and (cap is None or len(sim.records) < cap):
        rec = sim.step()
        if not rec.decision.field_updated or pl.fields.incremental is None:
            continue
        known = sim.sonar.known
        full = fmm_static_barrier(seed_phi(known.occ, known.raster.sd, pl.grid.res),
                                  pl.grid, pl.params.alpha_clip, pl.params.d_clip)
        assert pl.barrier.d_clip == pytest.approx(full.d_clip, rel=1e-12)
        assert np.abs(pl.barrier.h - full.h).max() <= 0.01, rec.k
        tc = arrival_time(known.occ, pl.grid, pl.world.goal, pl.fields.phi_goal,
                          pl.params.fmm_order)
        reach = tc.T < tc.unreachable_value
        got = pl.arrival.complete()  # the whole map (a lazy re-march's, finished on a copy)
        np.testing.assert_array_equal(got.T < got.unreachable_value, reach)
        assert (np.abs(got.T - tc.T)[reach] <= 0.005 * tc.T[reach] + 1e-9).all(), rec.k
        compared += 1
        windowed += (pl.fields.incremental.last_mode == "window"
                     and pl.fields.incremental_tc.last_mode == "window")
    assert compared >= 1
    if sc.sensing.mode == "local" and cap is None:
        assert windowed > 10  # the scans really took the window path


def test_a_removed_obstacle_node_falls_back_to_the_full_recompute():
    sim = Simulation(load_scenario("narrow-waterway"))
    inc = IncrementalBarrier(sim.planner.grid)
    raster = sim.world.raster
    inc.update(raster.occ, raster.sd)
    fewer = raster.occ.copy()
    fewer[np.argwhere(fewer)[0][0], :] = False  # one row of blocked nodes removed
    got = inc.update(fewer, raster.sd)
    full = fmm_static_barrier(seed_phi(fewer, raster.sd, sim.planner.grid.res),
                              sim.planner.grid)
    assert inc.last_mode == "full"
    np.testing.assert_array_equal(got.h, full.h)


def test_full_recompute_switch_gives_the_full_fields():
    sim = Simulation(load_scenario("moving-obstacles"), params={"incremental_fields": False})
    for _ in range(60):
        sim.step()
    assert sim.planner.fields.incremental is None


def test_incremental_barrier_with_a_band_in_metres():
    sim = Simulation(load_scenario("narrow-waterway"), params={"d_clip": 3.0})
    pl = sim.planner
    checked = 0
    while not sim.done and sim.t < 40:
        rec = sim.step()
        if rec.decision.field_updated and pl.fields.incremental._s is not None:
            known = sim.sonar.known
            full = fmm_static_barrier(seed_phi(known.occ, known.raster.sd, pl.grid.res),
                                      pl.grid, pl.params.alpha_clip, 3.0)
            assert pl.barrier.d_clip == 3.0
            assert np.abs(pl.barrier.h - full.h).max() <= 0.01, rec.k
            checked += pl.fields.incremental.last_mode == "window"
    assert checked > 5


def _random_world(seed: int, n: int = 120, res: float = 0.5):
    """Discs on an n x n grid, none within 10 m of the goal; the goal; a scan sequence
    (sonar discs revealing the obstacles cumulatively)."""
    from planner.world.grid import Grid

    rng = np.random.default_rng(seed)
    g = Grid((n, n), res, 0.0, 0.0)
    X, Y = g.mesh()
    size = n * res
    goal = tuple(float(v) for v in rng.uniform(0.2 * size, 0.8 * size, 2))
    truth = np.zeros((n, n), bool)
    for _ in range(int(rng.integers(8, 20))):
        cx, cy = rng.uniform(0, size, 2)
        truth |= np.hypot(X - cx, Y - cy) < rng.uniform(1.0, size / 10)
    truth &= np.hypot(X - goal[0], Y - goal[1]) > 10.0
    scans, known = [], np.zeros_like(truth)
    for _ in range(30):
        cx, cy = rng.uniform(0, size, 2)
        known = known | (truth & (np.hypot(X - cx, Y - cy) < rng.uniform(3.0, size / 4)))
        scans.append(known.copy())
    return g, goal, scans


def _assert_tc_equal(got, full, rel=0.005):
    reach = full.T < full.unreachable_value
    np.testing.assert_array_equal(got.T < got.unreachable_value, reach)
    assert (np.abs(got.T - full.T)[reach] <= rel * full.T[reach] + 1e-9).all()


@pytest.mark.parametrize("seed", range(4))
def test_incremental_arrival_equals_the_full_march_on_random_scans(seed):
    """Within 1 % on these cluttered worlds (gaps of a few cells between discs): a
    re-march in another order than scikit-fmm's full march differs by up to 0.6 % there,
    whether it re-marches the whole shadow (the kernel before the lazy one) or only the
    nodes that change; the bundled scenarios hold 0.5 % (above)."""
    from planner.fields.arrival_time import goal_phi
    from planner.fields.incremental_tc import IncrementalArrival

    g, goal, scans = _random_world(seed)
    phi_goal, _ = goal_phi(g, goal)
    inc = IncrementalArrival(g, goal, phi_goal)
    windowed = 0
    for occ in scans:
        got = inc.update(occ)
        _assert_tc_equal(got, arrival_time(occ, g, goal, phi_goal), rel=0.01)
        windowed += inc.last_mode == "window"
        # the finish on the changed nodes only is finish_arrival's, to the bit
        bare = np.where(np.isfinite(inc._T), inc._T, np.nan).reshape(occ.shape)
        whole = finish_arrival(bare, occ, g, goal, phi_goal)
        np.testing.assert_array_equal(got.T, whole.T)
        assert got.unreachable_value == whole.unreachable_value
    assert windowed >= 10


def test_the_remarch_stops_where_t_comes_back_and_a_full_heap_marches_afresh():
    """The lazy re-march marches fewer nodes than the map holds and leaves its work
    arrays clean; with a heap too small for the scan it reports it and the arrival
    time falls back to the full march, still equal to arrival_time."""
    from planner.fields import _fmm_kernel as K
    from planner.fields.arrival_time import goal_phi, march_arrival

    g, goal, scans = _random_world(7)
    phi_goal, _ = goal_phi(g, goal)
    ny, nx = g.shape
    raw = march_arrival(scans[0], g, phi_goal)
    T = np.where(np.isfinite(raw), raw, np.inf).ravel()
    work = K.Work(ny * nx)
    occ = scans[0]
    for nxt in scans[1:]:
        new = np.flatnonzero(nxt & ~occ)
        if new.size:
            marched = K.remarch(T, nxt.ravel(), new, ny, nx, g.res, True, work)[0]
            assert 0 <= marched < ny * nx
            assert not work.st.any()
        occ = nxt
    full = march_arrival(occ, g, phi_goal).ravel()
    np.testing.assert_array_equal(np.isfinite(T), np.isfinite(full))
    small = K.Work(ny * nx)
    small.hk, small.hp = small.hk[:4], small.hp[:4]
    T0 = np.where(np.isfinite(raw), raw, np.inf).ravel()
    new = np.flatnonzero(scans[-1] & ~scans[0])
    assert K.remarch(T0, scans[-1].ravel(), new, ny, nx, g.res, True, small)[0] == -1
    assert not small.st.any()

    from planner.fields.incremental_tc import IncrementalArrival

    inc = IncrementalArrival(g, goal, phi_goal)
    inc.update(scans[0])
    inc._work = small
    got = inc.update(scans[-1])
    assert inc.last_mode == "full"
    _assert_tc_equal(got, arrival_time(scans[-1], g, goal, phi_goal), rel=1e-12)


def test_the_distance_kernel_marches_as_scikit_fmm_to_the_last_bit():
    """Every node re-marched (all of them new): the kernel's march is scikit-fmm's
    narrow-band distance, bit for bit, on level sets with kinks and thin gaps."""
    import skfmm

    from planner.fields import _distance_kernel as K

    rng = np.random.default_rng(3)
    n, res, band = 60, 0.5, 9.0
    for _ in range(4):
        phi = np.where(rng.random((n, n)) < 0.15, -1.0, 1.0) * rng.uniform(0.01, res, (n, n))
        want = skfmm.distance(phi, dx=res, narrow=band)
        want = np.where(np.ma.getmaskarray(want), np.where(phi < 0, -band, band),
                        np.ma.getdata(want))
        d = np.full(n * n, 100.0)
        st, pos = np.zeros(n * n, np.int8), np.zeros(n * n, np.int64)
        assert K.remarch(d, phi.ravel(), st, pos, n, n, res, band, np.arange(n * n), 6,
                        np.empty(0)) == n * n
        np.testing.assert_array_equal(d.reshape(n, n), want)
        assert not st.any()  # the work array comes back clean


@pytest.mark.parametrize("seed", range(4))
def test_incremental_barrier_on_random_scans_equals_the_full_recompute(seed):
    """Cluttered worlds, 30 scans each: the re-march at the changed nodes only gives the
    full recompute's h to 1e-4 (the contract is 1e-2), and really re-marched."""
    g, _, scans = _random_world(seed)
    sd = np.full(g.shape, np.inf)  # no exact edge distances: phi is +-res
    inc = IncrementalBarrier(g)
    windowed = 0
    for occ in scans:
        got = inc.update(occ, sd)
        full = fmm_static_barrier(seed_phi(occ, sd, g.res), g)
        assert got.d_clip == pytest.approx(full.d_clip, rel=1e-12)
        assert np.abs(got.h - full.h).max() <= 1e-4
        windowed += inc.last_mode == "window"
    assert windowed >= 10


def _check_max_bounds(inc: IncrementalBarrier, occ: np.ndarray, res: float) -> None:
    """max(d) is the exact distance transform's maximum, attained where it says, and
    every node's bound is at least its exact distance."""
    from scipy import ndimage

    edt = ndimage.distance_transform_edt(~occ, sampling=res).ravel()
    s = inc._s
    assert s.top == edt.max()
    assert edt[s.top_at] == s.top
    assert (s.bounds.ub >= edt).all()


def test_max_distance_stays_exact_and_its_bounds_upper_bounds_over_every_scan():
    sim = Simulation(load_scenario("narrow-waterway"))
    pl = sim.planner
    checked, lowered = 0, 0
    while not sim.done:
        rec = sim.step()
        if not rec.decision.field_updated or pl.fields.incremental._s is None:
            continue
        _check_max_bounds(pl.fields.incremental, sim.sonar.known.occ, pl.grid.res)
        checked += pl.fields.incremental.last_mode == "window"
        b = pl.fields.incremental._s.bounds
        lowered = max(lowered, int((b.seen > 0).sum()))
    assert checked > 40
    assert lowered > 0  # the bounds were really checked against nodes blocked since


@pytest.mark.parametrize("budget, pending", [(0, 50_000), (20_000_000, 0)])
def test_max_distance_falls_back_to_a_fresh_transform_and_stays_exact(
        monkeypatch, budget, pending):
    """With no budget for checks, or no lag allowed, every lowered max(d) comes from a
    fresh distance transform: the same values, and the lag starts again."""
    import planner.fields.incremental as inc_mod

    monkeypatch.setattr(inc_mod, "CHECK_BUDGET", budget)
    monkeypatch.setattr(inc_mod, "PENDING_MAX", pending)
    g, _, scans = _random_world(1)
    sd = np.full(g.shape, np.inf)
    inc = IncrementalBarrier(g)
    fresh = 0
    for occ in scans:
        inc.update(occ, sd)
        if inc._s is not None:
            _check_max_bounds(inc, occ, g.res)
            fresh += inc._s.bounds.lag_n == 0 and inc.last_mode == "window"
    assert fresh >= 5


@pytest.mark.parametrize("seed", range(4))
def test_max_distance_is_exact_on_random_scans(seed):
    g, _, scans = _random_world(seed)
    sd = np.full(g.shape, np.inf)
    inc = IncrementalBarrier(g)
    for occ in scans:
        inc.update(occ, sd)
        if inc._s is not None:
            _check_max_bounds(inc, occ, g.res)
