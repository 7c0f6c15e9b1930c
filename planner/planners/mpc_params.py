"""The MPC's parameters (method page names; the paper's values as defaults), checked
on construction: a bad value raises ValueError naming `planner.params.<field>`."""

from __future__ import annotations

from dataclasses import dataclass
from importlib.util import find_spec
from typing import Literal

from planner.planners.base import check_range


def default_kernel() -> str:
    """"numba" when numba is installed (looked up without importing it), else "numpy"."""
    return "numba" if find_spec("numba") is not None else "numpy"




@dataclass(frozen=True)
class MPCParams:
    """Parameters of the MPC (method page names; paper values as defaults)."""

    gamma: float = 0.035
    """CBF decay rate per prediction step, in (0, 1]."""
    alpha_clip: float = 0.2
    """Clip level of the normalised obstacle distance (paper: 0.2)."""
    d_clip: float | None = None
    """Band width in metres; None uses the paper's alpha_clip * max(d)."""
    horizon: int = 20
    """Prediction horizon p, steps."""
    control_horizon: int = 1
    """Control horizon c (only the paper's c = 1 is implemented)."""
    dt: float = 0.1
    """Prediction and replanning step, seconds."""
    u_max: float = 2.0
    """Maximum surge speed, m/s."""
    r_max: float = 0.4
    """Maximum yaw rate, rad/s."""
    du_min: float = -0.2
    """Most negative surge change per step, m/s."""
    du_max: float = 0.1
    """Largest surge change per step, m/s."""
    dr_max: float = 0.15
    """Largest yaw-rate change per step, rad/s."""
    Q: float = 10.0
    """Weight of t_c at the predicted steps."""
    Qp: float = 10.0
    """Weight of t_c at the horizon's end."""
    R: float = 0.1
    """Weight of r^2."""
    heading_weight: float = 20.0
    """Heading cure weight w (departure from the paper); 0 = the paper's formulation."""
    no_reversing: bool = True
    """Enforce t_c(end) <= t_c(now)."""
    solver: Literal["sampled", "casadi"] = "sampled"
    """Exhaustive sampled search of the (u, r) box, or CasADi (gradient NLP)."""
    samples: int = 9
    """Samples per axis of the (u, r) box for the sampled search (and its refinement)."""
    rescue_samples: int = 25
    """Samples per axis of the rescue search: when the coarse and fine grids hold no
    feasible candidate, the whole box is searched again on this denser grid (a closer
    approximation of eq. 5's optimum, method page section 3); 0 = off, the search as it
    was before the rescue."""
    fallback: Literal["max-clearance", "least-violation"] = "max-clearance"
    """What a step takes when no candidate keeps the CBF: "max-clearance", the one whose
    lowest predicted h is highest (safety first: the most clearance it can keep over the
    horizon); or "least-violation", the one with the highest CBF margin (the chain
    before round 4: a slack on the decay condition, blind to how near the obstacle the
    rollout goes). The paper assumes eq. 5 is feasible (method page section 8)."""
    casadi_method: Literal["sqpmethod", "ipopt"] = "sqpmethod"
    """CasADi NLP solver: sqpmethod with qrqp, or Ipopt."""
    max_iter: int = 20
    """Iteration cap of the CasADi solver."""
    k_v: float = 1.43
    """Moving-obstacle propagation gain, s/m (0.7 m/s reaches about 2x further ahead)."""
    moving_prediction: Literal["translate", "static"] = "translate"
    """How predicted steps see the movers: "static" is the paper's eq. 5 (their field as
    it is at the step's start, for every predicted step); "translate" (default, a named
    cure) moves each mover's field by v t to predicted step t (method page section 7)."""
    fmm_order: int = 2
    """Fast-marching order (1 or 2)."""
    record_candidates: bool = False
    """Keep every sampled rollout and its feasibility in the step record (teaching view)."""
    incremental_fields: bool = True
    """After a scan, re-march h near the new obstacle nodes and T_C in their shadow only
    (planner/fields/incremental.py; equal to the full recompute within 1 % of d_clip and
    0.5 % of T_C); False recomputes both on the whole map every scan."""
    arrival_lazy: Literal["on", "off"] = "on"
    """T_C re-marched lazily (planner/fields/incremental_tc.py): after a scan the march
    stops once T_C is final within the horizon's reach of the vehicle (plus the look-ups'
    stencil), the rest is resumed when the vehicle comes near it; "off" marches to the
    end every scan (eager). Where the planner reads it, lazy T_C is eager's (the same
    events in the same order below the stop; tests/planner/fields/test_lazy_arrival.py); every
    bundled world's trajectory and both long studies' rows are the same either way.
    Only with the sampled solver and `incremental_fields` (CasADi's interpolant reads
    the whole map: eager)."""
    kernel: Literal["numba", "numpy"] = default_kernel()
    """Candidate evaluation of the sampled search: the compiled kernel (planner/planners/
    _kernel.py, the default when numba is installed) or the numpy reference; both choose
    the same (u, r) at every step."""
    current_aware: bool = True
    """Add the water current at the vehicle (`Observation.current`) to every predicted
    step's velocity (extension); False: the naive planner that ignores the current."""
    k_sigma: float = 2.0
    """Barrier inflation for estimated moving obstacles (`sensing.track_movers`), in
    standard deviations of their predicted position (extension); 0 = off. Has no effect
    on obstacles whose velocity is given."""

    def __post_init__(self) -> None:
        check_range("gamma", self.gamma, 0.0, 1.0, lo_open=True)
        check_range("alpha_clip", self.alpha_clip, 0.0, 1.0, lo_open=True)
        if self.d_clip is not None:
            check_range("d_clip", self.d_clip, 0.0, 1e4, lo_open=True)
        check_range("horizon", self.horizon, 1, 500)
        if self.control_horizon != 1:
            raise ValueError("planner.params.control_horizon: only c = 1 is implemented")
        check_range("dt", self.dt, 0.0, 2.0, lo_open=True)
        check_range("u_max", self.u_max, 0.0, 50.0, lo_open=True)
        check_range("r_max", self.r_max, 0.0, 10.0, lo_open=True)
        check_range("du_min", self.du_min, None, 0.0)
        check_range("du_max", self.du_max, 0.0, None, lo_open=True)
        check_range("dr_max", self.dr_max, 0.0, None, lo_open=True)
        for k in ("Q", "Qp", "R", "heading_weight", "k_v", "k_sigma"):
            check_range(k, getattr(self, k), 0.0)
        check_range("samples", self.samples, 3, 101)
        check_range("rescue_samples", self.rescue_samples, 0, 101)
        if 0 < self.rescue_samples < 3:
            raise ValueError("planner.params.rescue_samples: must be 0 (off) or >= 3")
        check_range("max_iter", self.max_iter, 1, 1000)
        if self.fmm_order not in (1, 2):
            raise ValueError("planner.params.fmm_order: must be 1 or 2")
        if self.kernel not in ("numba", "numpy"):
            raise ValueError("planner.params.kernel: must be 'numba' or 'numpy'")
        if self.kernel == "numba" and find_spec("numba") is None:
            raise ValueError("planner.params.kernel: 'numba' needs numba installed "
                             "(pip install numba), or use 'numpy'")
        if self.fallback not in ("max-clearance", "least-violation"):
            raise ValueError("planner.params.fallback: must be 'max-clearance' or "
                             "'least-violation'")
        if self.arrival_lazy not in ("on", "off"):
            raise ValueError("planner.params.arrival_lazy: must be 'on' or 'off'")
        if self.moving_prediction not in ("translate", "static"):
            raise ValueError("planner.params.moving_prediction: must be 'translate' or 'static'")

    def lazy_arrival(self) -> bool:
        """Whether T_C is re-marched lazily (`arrival_lazy`, the sampled solver with
        incremental fields)."""
        return (self.arrival_lazy == "on" and self.incremental_fields
                and self.solver == "sampled")

    @property
    def prediction_time_factor(self) -> float:
        """Multiplier of the predicted steps' time offsets in mover look-ups: 1 translates
        the movers with the prediction, 0 holds them where they are (paper eq. 5)."""
        return 1.0 if self.moving_prediction == "translate" else 0.0
