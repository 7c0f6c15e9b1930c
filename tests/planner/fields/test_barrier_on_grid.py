"""The barrier on the grid's own nodes (`BarrierField.on_grid`: the live view's and
REST's field) equals the barrier looked up on the whole mesh, for every planner with
moving terms, while a mover crosses the map, leaves it, and from a start at its edge."""

from __future__ import annotations

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.sim.simulation import Simulation


def _barrier(planner: str):
    """The planner's barrier once its sonar has seen a moving obstacle."""
    sim = Simulation(load_scenario("moving-obstacles"), planner)
    for _ in range(400):
        sim.step()
        if sim.planner.barrier.movers or sim.done:
            break
    return sim.planner.barrier


@pytest.mark.parametrize("planner", ["mpc-fmcbf", "mpc-apfcbf", "mpc-dc"])
def test_the_grid_field_is_the_whole_mesh_look_up(planner):
    b = _barrier(planner)
    assert b.movers, "the scenario has moving obstacles"
    X, Y = b.grid.mesh()
    for t in (0.0, 3.3, 17.0, 60.0, 400.0):  # 400 s: every mover long off the map
        full = b.evaluate(X, Y, t)
        grid = b.on_grid(t)
        assert np.abs(grid - full).max() <= 1e-12, t
        assert (grid < 1.0).sum() == (full < 1.0 - 1e-12).sum()
    # a term's reach: where it is below 1 at t = 0, and nothing of it elsewhere
    m = b.movers[0]
    iy0, iy1, ix0, ix1 = m.reach
    assert (m.h0[iy0:iy1 + 1, ix0:ix1 + 1] < 1.0).any()
    outside = np.ones(m.h0.shape, bool)
    outside[iy0:iy1 + 1, ix0:ix1 + 1] = False
    assert (m.h0[outside] >= 1.0).all()


def test_a_mover_at_the_maps_edge_clamps_as_the_look_up_does():
    # the look-up clamps at the border: a term touching the map's edge at t = 0 smears
    # along that edge as it moves away; on_grid must draw the same
    b = _barrier("mpc-fmcbf")
    X, Y = b.grid.mesh()
    for m in b.movers:
        m.h0 = np.roll(m.h0, -int(m.reach[2]), axis=1)  # its reach now at the left edge
        del m.reach  # found again from the new h0
        m.velocity = (1.5, -0.5)
    for t in (0.0, 5.0, 30.0):
        assert np.abs(b.on_grid(t) - b.evaluate(X, Y, t)).max() <= 1e-12, t
