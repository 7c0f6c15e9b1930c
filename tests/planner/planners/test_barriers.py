"""MPC-APFCBF and MPC-DC: only h differs from MPC-FMCBF, each keeps its own barrier."""

from __future__ import annotations

import numpy as np
import pytest

from planner.planners.apfcbf import APFCBFPlanner
from planner.planners.dc import DCPlanner, obstacle_circles
from planner.planners.mpc import MPCParams
from planner.sim.simulation import Simulation, World
from tests.helpers.worlds import WALLS, small

MPC_VARIANTS = ["mpc-fmcbf", "mpc-apfcbf", "mpc-dc"]


@pytest.mark.parametrize("cls", [APFCBFPlanner, DCPlanner])
def test_variants_share_objective_solver_and_parameters(cls):
    """Given MPC-FMCBF's barrier, a variant decides exactly as MPC-FMCBF does (the same
    objective, constraints and search: only h differs), and its own barrier is not
    MPC-FMCBF's; every MPC parameter is shared, with the same default."""
    mpc = {f: getattr(MPCParams(), f) for f in MPCParams.__dataclass_fields__}
    assert {f: getattr(cls.Params(), f) for f in mpc} == mpc
    full = {"incremental_fields": False}  # T_C from scratch each scan: the same in both
    sim = Simulation(small(WALLS, mode="local"), "mpc-fmcbf", full)
    for _ in range(40):  # mid-run: walls seen, the vehicle under way
        sim.step()
    obs = sim.observation()
    fmcbf = sim.planner
    fmcbf.update_fields(obs)
    variant = cls(cls.Params(**full), fmcbf.world)
    variant.update_fields(obs)
    assert not np.array_equal(variant.barrier.h, fmcbf.barrier.h)  # its own h
    variant.fields.barrier = fmcbf.barrier  # ... replaced by MPC-FMCBF's
    a, b = fmcbf.step(obs), variant.step(obs)
    assert (a.u, a.r, a.fallback, a.iterations) == (b.u, b.r, b.fallback, b.iterations)
    np.testing.assert_array_equal(a.predicted, b.predicted)
    assert (a.cbf_margin, a.no_reversing_margin, a.h, a.t_c) == \
        (b.cbf_margin, b.no_reversing_margin, b.h, b.t_c)


@pytest.mark.parametrize("planner", MPC_VARIANTS)
def test_each_mpc_variant_never_violates_its_own_barrier(planner):
    moving = {"kind": "circle", "center": [30, 4], "radius": 1.5, "velocity": [-0.4, 0.3]}
    sc = small(WALLS + [moving], mode="local", max_time=40.0)
    sim = Simulation(sc, planner)
    gamma, dt = sim.planner.params.gamma, sim.planner.params.dt
    checked = 0
    while not sim.done:
        rec = sim.step()
        d = rec.decision
        if d.fallback is not None:
            continue  # a fallback is recorded as such; it promises no constraint
        t = rec.t + dt * np.arange(len(d.predicted))
        h = sim.planner.barrier.evaluate(d.predicted[:, 0], d.predicted[:, 1], t)
        assert np.all(h[1:] - (1 - gamma) * h[:-1] >= -1e-9), f"step {rec.k}"
        assert d.cbf_margin >= -1e-9
        checked += 1
    assert checked > 100
    assert not sim.result().metrics.collided


def _fields(sc):
    w = World.build(sc)
    out = {}
    for name in MPC_VARIANTS:
        sim = Simulation(sc, name, world=w)
        sim.step()
        out[name] = sim.planner.barrier
    return w, out


def test_apf_field_is_flat_beyond_a_short_range_and_the_fmm_band_is_wider():
    sc = small(WALLS)
    w, f = _fields(sc)
    X, Y = w.grid.mesh()
    d = w.geometry.signed_distance(X, Y)
    rho0 = w.grid.res  # the default: one cell ("only the immediate grid")
    apf, fmm = f["mpc-apfcbf"].h, f["mpc-fmcbf"].h
    assert np.all(apf[d > rho0 + 0.1] == 1.0)  # 0.1 m: the march's own error
    assert np.all(apf[(d > 0.3) & (d < rho0 - 0.3)] < 1.0)
    band = {k: float(d[(v < 1.0) & (d > 0)].max()) for k, v in (("apf", apf), ("fmm", fmm))}
    assert band["apf"] <= rho0 + 0.1
    assert band["fmm"] > 1.5 * band["apf"]
    # all three barriers: negative inside obstacles, 1 far away
    for h in f.values():
        assert np.all(h.h[d < -1.0] < 0)
        assert h.h[d > 12].min() == pytest.approx(1.0)


def test_dc_circles_enclose_every_detected_cell():
    sc = small(WALLS)
    w = World.build(sc)
    occ = w.raster.occ
    for tile in (0.0, 4.0):
        c = obstacle_circles(occ, w.grid, tile)
        iy, ix = np.nonzero(occ)
        x, y = w.grid.x0 + ix * w.grid.res, w.grid.y0 + iy * w.grid.res
        inside = (np.hypot(x[:, None] - c[:, 0], y[:, None] - c[:, 1]) <= c[:, 2]).any(axis=1)
        assert inside.all()
    assert len(obstacle_circles(occ, w.grid, 4.0)) > len(obstacle_circles(occ, w.grid, 0.0))


def test_unknown_parameter_of_a_variant_is_refused():
    from planner.planners.base import ParamError

    with pytest.raises(ParamError, match="rho0"):
        Simulation(small([]), "mpc-apfcbf", {"rho0": -1})
    with pytest.raises(ParamError, match="tile"):
        Simulation(small([]), "mpc-fmcbf", {"tile": 3})
