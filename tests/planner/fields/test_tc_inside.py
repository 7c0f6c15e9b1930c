"""The T_C switch (`MPCParams.tc_inside`, arrival_time's `extend_cells`): "masked" leaves
every known obstacle node at the unreachable value, "continued" (the default, bits
unchanged) continues T_C from the water; the incremental re-march gives the full
function's map under both, and an MPC run takes the switch."""

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.fields.arrival_time import EXTEND_CELLS, arrival_time
from planner.fields.incremental_tc import IncrementalArrival
from planner.sim.simulation import Simulation
from planner.world.grid import Grid


def _wall_world():
    g = Grid((41, 41), 0.5, 0.0, 0.0)
    occ = np.zeros(g.shape, bool)
    occ[10:31, 18:23] = True  # a wall five cells thick
    return g, occ


def test_masked_leaves_every_obstacle_node_unreachable_and_continued_rises_into_it():
    g, occ = _wall_world()
    goal = (18.0, 10.0)
    masked = arrival_time(occ, g, goal, extend_cells=0)
    cont = arrival_time(occ, g, goal)
    assert (masked.T[occ] == masked.unreachable_value).all()
    assert np.array_equal(masked.T[~occ], cont.T[~occ])  # the water is the same march
    # continued: the wall's first node lies one cell above the water next to it
    assert cont.T[20, 18] == pytest.approx(cont.T[20, 17] + g.res, abs=1e-9)
    assert cont.T[20, 18] < cont.unreachable_value
    # the wall's middle column is 2 <= EXTEND_CELLS cells from the water: continued too
    assert 2 <= EXTEND_CELLS and cont.T[20, 20] < cont.unreachable_value


@pytest.mark.parametrize("lazy", [False, True])
def test_the_incremental_re_march_gives_the_full_map_when_masked(lazy):
    g, occ = _wall_world()
    goal = (18.0, 10.0)
    from planner.fields.arrival_time import goal_phi

    phi, _ = goal_phi(g, goal)
    inc = IncrementalArrival(g, goal, phi, lazy=lazy, extend_cells=0)
    grown = np.zeros_like(occ)
    for rows in (slice(10, 15), slice(10, 25), slice(10, 31)):  # the wall revealed in parts
        grown[rows, 18:23] = True
        got = inc.update(grown, at=(10.0, 10.0, 30.0) if lazy else None).complete()
        ref = arrival_time(grown, g, goal, extend_cells=0)
        reach = ref.T < ref.unreachable_value
        assert (got.T[~reach] >= got.unreachable_value).all()
        assert np.allclose(got.T[reach], ref.T[reach], rtol=0.005)


def test_an_mpc_run_takes_the_switch_and_masked_changes_the_run():
    sc = load_scenario("narrow-waterway")
    sims = {v: Simulation(sc, params={"tc_inside": v}) for v in ("continued", "masked")}
    for sim in sims.values():
        for _ in range(300):
            sim.step()
    pl = sims["masked"].planner
    known = sims["masked"].sonar.known.occ
    T = pl.arrival.complete()
    assert known.any() and (T.T[known] == T.unreachable_value).all()
    Tc = sims["continued"].planner.arrival.complete()
    assert (Tc.T[sims["continued"].sonar.known.occ] < Tc.unreachable_value).any()
