"""The lazy T_C re-march (MPCParams.arrival_lazy, planner/fields/incremental_tc.py): T_C
where the planner reads it equals the eager re-march's, the completed map equals the
full recompute, completing never changes the run, and the large coast runs on it."""

import hashlib

import numpy as np
import pytest

from planner.cli import main
from planner.contract.scenario import load_scenario
from planner.fields.arrival_time import EXTEND_CELLS, arrival_time
from planner.fields.incremental_tc import IncrementalArrival, read_cells
from planner.planners.mpc_fields import reach as mpc_reach
from planner.planners.mpc_params import MPCParams
from planner.sim.simulation import Simulation
from planner.world.interp import bilinear

REL = 0.005  # the incremental fields' T_C tolerance (tests/planner/fields/test_incremental.py)


def _read_window(grid, x, y, reach):
    """The nodes a step at (x, y) reads: the horizon's reach plus the bilinear stencil and
    descent_at's cell (read_cells without the finish's own EXTEND_CELLS margin)."""
    c = read_cells(grid, reach) - EXTEND_CELLS
    fx, fy = (x - grid.x0) / grid.res, (y - grid.y0) / grid.res
    ny, nx = grid.shape
    return (slice(max(0, int(np.floor(fy)) - c), min(ny, int(np.ceil(fy)) + c + 1)),
            slice(max(0, int(np.floor(fx)) - c), min(nx, int(np.ceil(fx)) + c + 1)))


def _assert_close(got, ref, where):
    """Within REL where `ref` is reachable; unreachable (each map its own value) where not."""
    g, r = got.T[where], ref.T[where]
    reach = r < ref.unreachable_value
    assert (g[~reach] >= got.unreachable_value).all()
    assert (g[reach] < got.unreachable_value).all()
    d = np.abs(g - r)[reach]
    assert (d <= REL * r[reach] + 1e-9).all(), d.max()


def _lazy_against_eager(name, max_time=None):
    """Every step of a lazy run: T_C on the step's read window against the eager re-march
    of the same scans; at every scan the completed map against the full recompute."""
    sim = Simulation(load_scenario(name), params={"arrival_lazy": "on"})
    pl = sim.planner
    eager = IncrementalArrival(pl.grid, pl.world.goal, pl.fields.phi_goal, pl.params.fmm_order)
    ref, scans, paused = None, 0, 0
    while not sim.done and (max_time is None or sim.t < max_time):
        x, y, reach = mpc_reach(sim.observation(), pl.params)  # where this step reads T_C
        rec = sim.step()
        occ = sim.sonar.known.occ
        if rec.decision.field_updated or ref is None:
            ref = eager.update(occ)
            full = arrival_time(occ, pl.grid, pl.world.goal, pl.fields.phi_goal,
                                pl.params.fmm_order)
            _assert_close(pl.arrival.complete(), full, slice(None))
            scans += 1
        paused = max(paused, pl.fields.incremental_tc._work.nu)
        _assert_close(pl.arrival, ref, _read_window(pl.grid, x, y, reach))
    return sim, scans, paused


def test_lazy_t_c_on_narrow_waterway_equals_eager_where_read_and_full_when_completed():
    sim, scans, paused = _lazy_against_eager("narrow-waterway")
    assert sim.planner.fields.incremental_tc.lazy and scans > 10
    assert paused > 0  # the march really paused (nodes left open for later)
    assert sim.status == "reached"


def test_lazy_t_c_on_the_large_coast_first_60_s_and_collision_free():
    sim, scans, paused = _lazy_against_eager("archipelago-500m", max_time=60.0)
    assert sim.planner.fields.incremental_tc.lazy and scans > 10 and paused > 0
    m = sim.result().metrics
    assert not m.collided and sim.status in ("running", "reached")
    assert m.min_clearance > 0


def _trajectory_hash(name, complete_between, max_time):
    sim = Simulation(load_scenario(name), params={"arrival_lazy": "on"})
    hx = hashlib.sha1()
    while not sim.done and sim.t < max_time:
        rec = sim.step()
        hx.update(np.float64([rec.decision.u, rec.decision.r]).tobytes())
        hx.update(sim.planner.arrival.T.tobytes())  # the lazy map as the step read it
        if complete_between:
            sim.field_snapshot()  # the whole map, as the live view and REST ask for it
            sim.planner.inspect(sim.observation())  # the candidate view at a pause
    return hx.hexdigest(), sim.planner.fields.incremental_tc._work.nu


def test_completing_the_field_does_not_change_the_run():
    """The viewer's complete() and the candidate view work on a copy: with or without
    them between steps, the same decisions and the same lazy map."""
    plain, nu = _trajectory_hash("narrow-waterway", False, 40.0)
    looked, _ = _trajectory_hash("narrow-waterway", True, 40.0)
    assert plain == looked
    assert nu > 0  # there was a paused march to complete


def test_a_completed_field_from_an_earlier_scan_is_refused():
    """A lazy map is completed from the planner's paused march, which a later scan has
    moved on: an old one is refused rather than completed wrongly."""
    sim = Simulation(load_scenario("narrow-waterway"), params={"arrival_lazy": "on"})
    sim.step()
    first = sim.planner.arrival
    assert first.complete() is first.complete()  # cached: one completion per scan
    while not sim.done and sim.planner.arrival._generation == first._generation:
        sim.step()
    assert sim.planner.arrival._generation != first._generation
    with pytest.raises(ValueError, match="earlier scan"):
        first.complete()


def test_lazy_is_the_default_and_never_with_casadi_or_full_fields():
    assert MPCParams().arrival_lazy == "on" and MPCParams().lazy_arrival()
    assert not MPCParams(arrival_lazy="off").lazy_arrival()
    assert not MPCParams(solver="casadi").lazy_arrival()
    assert not MPCParams(incremental_fields=False).lazy_arrival()
    for value, lazy in (({}, True), ({"arrival_lazy": "off"}, False)):
        sim = Simulation(load_scenario("narrow-waterway"), params=value)
        sim.step()
        assert sim.planner.fields.incremental_tc.lazy is lazy


@pytest.mark.parametrize("value", ["maybe", "", 1, "auto"])
def test_arrival_lazy_is_checked(value):
    with pytest.raises(ValueError, match="planner.params.arrival_lazy"):
        MPCParams(arrival_lazy=value)


def test_the_cli_refuses_a_bad_arrival_lazy_naming_it(capsys):
    assert main(["run", "convergence", "--param", "arrival_lazy=maybe"]) == 2
    err = capsys.readouterr().err
    assert "planner.params.arrival_lazy" in err and "Traceback" not in err


def test_the_candidate_view_at_paused_nodes_leaves_the_lazy_march_alone():
    """inspect() where the march is paused reads a completed copy: the paused march
    does not advance (a step there would resume it), and it scores on final values."""
    from dataclasses import replace

    sim = Simulation(load_scenario("narrow-waterway"), params={"arrival_lazy": "on"})
    pl = sim.planner
    while sim.t < 20.0:
        sim.step()
    w = pl.fields.incremental_tc._work
    k = int(np.flatnonzero(w.paused == 1)[0])
    g = pl.grid
    iy, ix = divmod(k, g.shape[1])
    obs = replace(sim.observation(), x=g.x0 + ix * g.res, y=g.y0 + iy * g.res)
    before = (w.st.copy(), pl.fields.incremental_tc._T.copy(), w.nu, w.hn)
    lazy_map = pl.arrival
    d = pl.inspect(obs)
    assert pl.arrival is lazy_map and w.nu == before[2] and w.hn == before[3]
    np.testing.assert_array_equal(w.st, before[0])
    np.testing.assert_array_equal(pl.fields.incremental_tc._T, before[1])
    assert d.t_c == pytest.approx(float(bilinear(lazy_map.complete().T, g, obs.x, obs.y)))
    pl.update_fields(obs)  # a step there resumes the march
    assert w.nu < before[2] and pl.fields.incremental_tc.resumed > 0


@pytest.mark.parametrize("seed", range(3))
def test_lazy_arrival_on_random_scans_and_moves(seed):
    """Random scans and vehicle moves on cluttered worlds: the read square as the eager
    re-march's (within REL), the completed map the whole-map finish of the finished
    march to the bit, and the full march's within 1 % (as the eager re-march there)."""
    from planner.fields._fmm_kernel import remarch
    from planner.fields.arrival_time import finish_arrival, goal_phi
    from tests.planner.fields.test_incremental import _assert_tc_equal, _random_world

    g, goal, scans = _random_world(seed)
    phi_goal, _ = goal_phi(g, goal)
    eager = IncrementalArrival(g, goal, phi_goal)
    lazy = IncrementalArrival(g, goal, phi_goal, lazy=True)
    rng = np.random.default_rng(seed)
    ny, nx = g.shape
    paused = 0
    for occ in scans:
        ref = eager.update(occ)
        x, y = rng.uniform(0, nx * g.res, 2)
        got = lazy.update(occ, at=(x, y, 4.0))
        for _ in range(3):  # the vehicle moves between scans
            _assert_close(got, ref, _read_window(g, x, y, 4.0))
            x, y = np.clip(np.array([x, y]) + rng.uniform(-3, 3, 2), 0, (nx - 1) * g.res)
            got = lazy.ensure(x, y, 4.0)
        paused = max(paused, lazy._work.nu)
        done = got.complete()
        T, c = lazy._T.copy(), lazy._work.copy()
        remarch(T, occ.ravel(), np.empty(0, np.int64), ny, nx, g.res, True, c,
                box=np.array([0, ny - 1, 0, nx - 1]))
        whole = finish_arrival(np.where(np.isfinite(T), T, np.nan).reshape(occ.shape), occ,
                               g, goal, phi_goal)
        np.testing.assert_array_equal(done.T, whole.T)
        assert done.unreachable_value == whole.unreachable_value
        _assert_tc_equal(done, arrival_time(occ, g, goal, phi_goal), rel=0.01)
    assert paused > 0


def test_the_read_set_of_a_point_off_the_grid_is_its_border():
    from planner.fields.arrival_time import goal_phi
    from planner.world.grid import Grid

    g = Grid((40, 50), 0.5, 0.0, 0.0)
    lazy = IncrementalArrival(g, (5.0, 5.0), goal_phi(g, (5.0, 5.0))[0], lazy=True)
    box = lazy._box(-100.0, 500.0, 1.0)
    c = read_cells(g, 1.0)
    assert list(box) == [39 - c, 39, 0, c]  # the top-left corner's square, not empty
