"""Incremental fields against the full recompute over every scan of every bundled
scenario: h within 1 % of d_clip (h is d / d_clip, so 0.01 in h), the same d_clip;
T_C within 0.5 % of the full arrival_time() at every reachable node, the same nodes
unreachable."""

import numpy as np
import pytest

from planner.fields.arrival_time import arrival_time
from planner.fields.barrier import fmm_static_barrier
from planner.fields.incremental import IncrementalBarrier
from planner.grid import seed_phi
from planner.scenario import bundled_names, load_scenario
from planner.sim import Simulation


@pytest.mark.parametrize("name", bundled_names())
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
        if not rec.decision.field_updated or pl._incremental is None:
            continue
        known = sim.sonar.known
        full = fmm_static_barrier(seed_phi(known.occ, known.raster.sd, pl.grid.res),
                                  pl.grid, pl.params.alpha_clip, pl.params.d_clip)
        assert pl.barrier.d_clip == pytest.approx(full.d_clip, rel=1e-12)
        assert np.abs(pl.barrier.h - full.h).max() <= 0.01, rec.k
        tc = arrival_time(known.occ, pl.grid, pl.world.goal, pl._phi_goal,
                          pl.params.fmm_order)
        reach = tc.T < tc.unreachable_value
        np.testing.assert_array_equal(pl.arrival.T < pl.arrival.unreachable_value, reach)
        assert (np.abs(pl.arrival.T - tc.T)[reach] <= 0.005 * tc.T[reach] + 1e-9).all(), rec.k
        compared += 1
        windowed += (pl._incremental.last_mode == "window"
                     and pl._incremental_tc.last_mode == "window")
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
    assert sim.planner._incremental is None


def test_incremental_barrier_with_a_band_in_metres():
    sim = Simulation(load_scenario("narrow-waterway"), params={"d_clip": 3.0})
    pl = sim.planner
    checked = 0
    while not sim.done and sim.t < 40:
        rec = sim.step()
        if rec.decision.field_updated and pl._incremental._s is not None:
            known = sim.sonar.known
            full = fmm_static_barrier(seed_phi(known.occ, known.raster.sd, pl.grid.res),
                                      pl.grid, pl.params.alpha_clip, 3.0)
            assert pl.barrier.d_clip == 3.0
            assert np.abs(pl.barrier.h - full.h).max() <= 0.01, rec.k
            checked += pl._incremental.last_mode == "window"
    assert checked > 5
