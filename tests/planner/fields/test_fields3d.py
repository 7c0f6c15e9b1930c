"""The 3D fields (issue 22): distances against analytic ones (a sphere, a plane, a box)
within one cell, T_C in open water against the straight-line distance, and the
incremental updates against the full march after every scan of a sequence."""

import numpy as np
import pytest

from planner.fields import _fmm_kernel as k2
from planner.fields import _fmm_kernel3d as k3
from planner.fields.arrival3d import READ_MARGIN_3D, arrival_time3d, read_box
from planner.fields.arrival_time import goal_phi, march_arrival
from planner.fields.barrier3d import fmm_static_barrier3d
from planner.fields.incremental3d import IncrementalArrival3D, IncrementalBarrier3D
from planner.world.grid import Grid
from planner.world.grid3d import Grid3D, Raster3D, near_boundary3d, seed_phi3d

GRID = Grid3D.for_map(24.0, 20.0, 0.5, -10.0, 0.0, 0.5)
X, Y, Z = GRID.mesh()


def _raster(sd_true: np.ndarray) -> Raster3D:
    occ = sd_true <= 0
    sd = np.where(occ, -np.inf, np.inf)
    band = near_boundary3d(occ)
    sd[band] = sd_true[band]
    return Raster3D(GRID, occ, sd)


def _box_sd(c, half):
    q = np.stack([np.abs(X - c[0]) - half[0], np.abs(Y - c[1]) - half[1],
                  np.abs(Z - c[2]) - half[2]])
    out = np.sqrt((np.maximum(q, 0) ** 2).sum(axis=0))
    return out + np.minimum(q.max(axis=0), 0)


SHAPES = {
    "sphere": np.sqrt((X - 12) ** 2 + (Y - 10) ** 2 + (Z + 5) ** 2) - 3.0,
    "plane": Z - (-7.3 + 0.1 * X),  # a sloping seabed's half-space (not unit normal)
    "box": _box_sd((12.0, 10.0, -5.0), (4.0, 2.5, 1.5)),
}
SHAPES["plane"] = SHAPES["plane"] / np.sqrt(1 + 0.1 ** 2)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_the_barrier_distance_is_the_analytic_one_within_a_cell(name):
    truth = SHAPES[name]
    r = _raster(truth)
    band = 4.0
    b = fmm_static_barrier3d(seed_phi3d(r.occ, r.sd, GRID), GRID, d_clip=band)
    d = b.h * band
    inside = np.abs(truth) < band - GRID.res  # where the clipped field is distance
    assert inside.sum() > 1000
    assert np.abs(d - truth)[inside].max() <= GRID.res
    assert (b.h[truth <= 0] <= 0).all()  # signed: never positive inside


def test_t_c_in_open_water_is_the_straight_line_distance_within_a_cell():
    goal = (20.0, 15.0, -4.0)
    tc = arrival_time3d(np.zeros(GRID.shape, bool), GRID, goal)
    dist = np.sqrt((X - goal[0]) ** 2 + (Y - goal[1]) ** 2 + (Z - goal[2]) ** 2)
    assert np.abs(tc.T - dist).max() <= GRID.res
    assert np.argmin(tc.T) == np.argmin(dist)


def _scans():
    """A known map growing over five scans of a wall with a gap under a sloping
    seabed and the surface known from the start."""
    truth = ((np.abs(X - 12) < 1.2) & (Y < 14)) | (Z >= 0) | (Z <= -9 + 0.15 * Y)
    known = Z >= 0
    out = []
    for k in range(5):
        vx, vy, vz = 4.0 + 3 * k, 3.0 + 2.5 * k, -5.0
        known = known | (truth & ((X - vx) ** 2 + (Y - vy) ** 2 + (Z - vz) ** 2 <= 64))
        out.append((known.copy(), (vx, vy, vz)))
    return out


def test_the_incremental_barrier_is_the_full_march_after_every_scan():
    sd = np.where(Z >= 0, -np.inf, np.inf)
    inc = IncrementalBarrier3D(GRID)
    modes = []
    for known, _ in _scans():
        got = inc.update(known, sd)
        modes.append(inc.last_mode)
        full = fmm_static_barrier3d(seed_phi3d(known, sd, GRID), GRID)
        assert got.d_clip == pytest.approx(full.d_clip, rel=1e-12)
        assert np.abs(got.h - full.h).max() <= 1e-3  # 0.1 % of d_clip (2D: 1 %)
    assert modes[0] == "full" and set(modes[1:]) == {"window"}


@pytest.mark.parametrize("lazy", [False, True])
def test_the_incremental_arrival_is_the_full_march_after_every_scan(lazy):
    goal = (20.0, 17.0, -2.0)
    inc = IncrementalArrival3D(GRID, goal, lazy=lazy)
    for known, (vx, vy, vz) in _scans():
        got = inc.update(known, at=(vx, vy, vz, 4.0) if lazy else None)
        full = arrival_time3d(known, GRID, goal)
        reach = full.T < full.unreachable_value
        done = got.complete()
        np.testing.assert_array_equal(done.T < done.unreachable_value, reach)
        assert (np.abs(done.T - full.T)[reach] <= 0.005 * full.T[reach] + 1e-9).all()
        # where the step reads it, the lazy map is final: the eager map's values
        b = read_box(GRID, vx, vy, vz, 4.0, READ_MARGIN_3D)
        sl = np.s_[b[0]:b[1] + 1, b[2]:b[3] + 1, b[4]:b[5] + 1]
        ok = reach[sl] & ~known[sl]
        assert (np.abs(got.T[sl] - full.T[sl])[ok] <= 0.005 * full.T[sl][ok] + 1e-9).all()
    assert inc.last_mode == "window"


@pytest.mark.parametrize("lazy", [False, True])
def test_the_3d_arrival_kernel_on_one_layer_is_the_2d_kernel_to_the_bit(lazy):
    g = Grid((60, 70), 0.5)
    gx, gy = g.mesh()
    phi, _ = goal_phi(g, (30.0, 25.0))
    b0 = (np.abs(gx - 15) < 1) & (gy < 20)
    b1 = b0 | ((np.abs(gy - 15) < 1) & (gx > 8) & (gx < 25))
    raw = march_arrival(b0, g, phi)
    T0 = np.where(np.isfinite(raw), raw, np.inf).ravel()
    new = np.flatnonzero(b1 & ~b0)
    Ta, Tb = T0.copy(), T0.copy()
    wa, wb = k2.Work(Ta.size), k3.Work(Tb.size)
    ra = k2.remarch(Ta, b1.ravel(), new, 60, 70, 0.5, True, wa,
                    box=np.array([8, 25, 4, 20]) if lazy else None)
    rb = k3.remarch(Tb, new, (1, 60, 70), (0.5, 0.5, 0.5), True, wb,
                    box=np.array([0, 0, 8, 25, 4, 20]) if lazy else None)
    assert ra == rb and ra[0] > 100
    np.testing.assert_array_equal(Ta, Tb)


def test_the_seed_is_safe_at_a_walls_top_edge():
    """A wall whose top lies between two layers: the field near its edge never reads
    farther from the wall than the wall is (planner/world/geometry3d.py edge_safe), and
    stays within a cell of the exact distance."""
    from types import SimpleNamespace as NS

    from planner.world.geometry3d import build_geometry3d, rasterise3d
    from planner.world.grid3d import Grid3D
    from planner.world.seabed import build_seabed

    g = Grid3D.for_map(20.0, 12.0, 1.0, -8.0, 0.0, 1.0)
    wall = NS(kind="polygon", points=[(9.0, 0.0), (11.0, 0.0), (11.0, 12.0), (9.0, 12.0)],
              velocity=None, moving=False, z_max=-3.2)
    geo = build_geometry3d([wall], build_seabed(None, 20.0, 12.0, -8.0, 0.0), 0.0)
    r = rasterise3d(geo, g)
    band = 3.0
    d = fmm_static_barrier3d(seed_phi3d(r.occ, r.sd, g), g, d_clip=band).h * band
    gx, gy, gz = g.mesh()
    exact = geo.signed_distance(gx, gy, gz)
    near = (exact > 0) & (exact < band - 1.0) & (np.abs(gx - 10) < 4)
    assert near.sum() > 100
    seed = near & (np.abs(gz - -3.0) < 0.5) & (np.abs(gx - 10) <= 1)  # over the top
    np.testing.assert_allclose(d[seed], exact[seed], atol=1e-3)  # 0.2 m, not 1 m
    # the march itself errs near a convex edge (the fast march's overestimate there),
    # less than a quarter cell, and everywhere within a cell
    assert (d[near] <= exact[near] + 0.25 * g.res).all()
    assert (np.abs(d - exact)[near] <= g.res).all()


def test_the_incremental_finish_is_the_whole_map_finish_to_the_bit():
    """finish_changed (its ball offsets away from the border, the border's loops) writes
    at the changed nodes what finish_all writes over the whole map."""
    from planner.fields.arrival3d import finish3d

    inc = IncrementalArrival3D(GRID, (20.0, 17.0, -2.0))
    for known, _ in _scans():
        got = inc.update(known)
        ref = finish3d(inc._T.reshape(GRID.shape), known, GRID, inc.phi_goal)
        np.testing.assert_array_equal(got.T, ref.T)
        assert got.unreachable_value == ref.unreachable_value


def test_a_moving_prisms_barrier_reaches_further_ahead_in_3d():
    """The velocity-stretched field of a mover rising as it goes (its velocity's vertical
    part counts): lower h ahead of it than behind at the same distance, translated by
    v t, and the exact distance's sign."""
    from planner.contract.scenario import load_scenario
    from planner.fields.barrier3d import moving_term3d
    from planner.world.geometry import moving_obstacles
    from planner.world.geometry3d import moving_prisms

    sc = load_scenario("seamount")
    mover = [m for m in moving_prisms(sc) if m.vz][0]
    assert mover.velocity3 == (0.3, 0.0, 0.05) and moving_obstacles(sc)
    g = Grid3D.for_map(100.0, 100.0, 0.5, -20.0, 0.0, 0.5)
    term = moving_term3d(mover, g, 2.0, 1.43)
    cx, cy, r = mover.plane.circle
    zc = (mover.z_min + mover.z_max) / 2
    ahead = term.evaluate(cx + r + 1.0, cy, zc, 0.0)
    behind = term.evaluate(cx - r - 1.0, cy, zc, 0.0)
    assert ahead < behind < 1.0
    assert term.evaluate(cx, cy, zc, 0.0) < 0  # inside
    t = 10.0  # 3 m east and 0.5 m up later: the same field, moved
    assert term.evaluate(cx + r + 1.0 + 3.0, cy, zc + 0.5, t) == pytest.approx(ahead)
