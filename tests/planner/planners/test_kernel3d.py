"""The compiled 3D MPC step equals its numpy reference to the bit (issue 22): every
candidate's rollout, cost and margins, the chosen (u, r, w), the fallback and the
iterations, with and without a mover, k_sigma inflation and a current, feasible and
not."""

import numpy as np
import pytest

from planner.fields.barrier3d import MovingTerm3D
from planner.planners import _kernel3d as K
from planner.planners.mpc3d_eval import FINE_SAMPLES, FINE_W, Problem, sampled_numpy
from planner.world.grid3d import Grid3D

GRID = Grid3D.for_map(20.0, 20.0, 0.5, -10.0, 0.0, 0.5)
X, Y, Z = GRID.mesh()
NAMES = ("u", "r", "w", "X", "Y", "Z", "psi_end", "cost", "cbf_margin", "nr_margin",
         "h_min")


def _problem(seed: int, movers: bool, blocked: bool) -> Problem:
    rng = np.random.default_rng(seed)
    h = np.clip(np.sin(X / 3 + seed) * np.cos(Y / 4) + 0.3 * Z / 10 + 0.7, -1, 1)
    if blocked:
        h = h - 2.0  # nothing keeps the CBF: the rescue and the fallback
    T = np.hypot(X - 18, Y - 18) + np.abs(Z + 5) + 0.3 * np.sin(X + seed)
    ms, mu = [], None
    if movers:
        pg = Grid3D((8, 9, 10), 0.5, 0.5, 6.0, 7.0, -7.0)
        ms = [MovingTerm3D(0, pg, rng.uniform(-0.5, 1, pg.shape), (0.3, -0.2, 0.05))]
        mu = rng.uniform(0, 0.3, (1, 21))
    x, y = rng.uniform(3, 10, 2)
    return Problem(x, y, rng.uniform(-8, -2), rng.uniform(-3, 3), 1.5, 0.1, 20, GRID, h, T,
                   ms, 10.0, 10.0, 0.1, 0.5, 0.035, 20.0, 1.0,
                   tuple(rng.uniform(-0.1, 0.1, 3)), mu)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("movers", [False, True])
@pytest.mark.parametrize("blocked", [False, True])
def test_the_kernel_chooses_what_numpy_chooses_to_the_bit(seed, movers, blocked):
    pb = _problem(seed, movers, blocked)
    box = (0.4, 0.7, -0.1, 0.2, -0.3, 0.25)
    for fallback in ("max-clearance", "least-violation"):
        ev, k, fb, it = sampled_numpy(pb, box, 9, 5, 7, True, fallback)
        cfg = K.config(pb.x, pb.y, pb.z, pb.psi, dt=pb.dt, horizon=pb.horizon, grid=GRID,
                       t0=pb.t, mover_time_scale=1.0, Q=pb.Q, Qp=pb.Qp, R=pb.R, Rw=pb.Rw,
                       gamma=pb.gamma, heading_weight=pb.heading_weight, current=pb.current)
        out = K.sampled(cfg, box, 9, 5, FINE_SAMPLES, FINE_W, 7, True, 1e-9, pb.h, pb.T,
                        K.pack_movers(pb.movers), pb.mu,
                        max_clearance=fallback == "max-clearance")
        for i, name in enumerate(NAMES):
            np.testing.assert_array_equal(getattr(ev, name), out[i], err_msg=name)
        assert (out[11], out[12]) == (ev.h0, ev.tc0)
        assert (out[13], out[14], out[15]) == (k, fb, it)
        if blocked:  # the rescue ran and the fallback chose
            assert fb == fallback and it == 3
        elif not movers:
            assert fb is None and it == 2
