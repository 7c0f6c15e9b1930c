"""The MPC's parameters (method page names; the paper's values as defaults): a strict,
frozen pydantic dataclass whose bounds, units and descriptions are its JSON Schema; a bad
value raises ParamError naming `planner.params.<field>`."""

from __future__ import annotations

from importlib.util import find_spec
from typing import Annotated, Literal

from planner.planners.base import param, typed_params


def default_kernel() -> str:
    """"numba" when numba is installed (looked up without importing it), else "numpy"."""
    return "numba" if find_spec("numba") is not None else "numpy"


@typed_params
class MPCParams:
    """Parameters of the MPC (method page names; paper values as defaults)."""

    gamma: Annotated[float, param(
        "CBF decay rate per prediction step (paper: 0.035).", "1/step", gt=0.0, le=1.0)] = 0.035
    alpha_clip: Annotated[float, param(
        "Clip level of the normalised obstacle distance, a fraction of max(d) (paper: 0.2).",
        gt=0.0, le=1.0)] = 0.2
    d_clip: Annotated[float | None, param(
        "Band width of the barrier; null uses the paper's alpha_clip * max(d).",
        "m", gt=0.0, le=1e4)] = None
    horizon: Annotated[int, param("Prediction horizon p (paper: 20).", "steps", ge=1, le=500)] = 20
    control_horizon: Annotated[int, param(
        "Control horizon c (only the paper's c = 1 is implemented).", "steps", ge=1, le=1)] = 1
    dt: Annotated[float, param("Prediction and replanning step.", "s", gt=0.0, le=2.0)] = 0.1
    u_max: Annotated[float, param("Maximum surge speed.", "m/s", gt=0.0, le=50.0)] = 2.0
    r_max: Annotated[float, param("Maximum yaw rate.", "rad/s", gt=0.0, le=10.0)] = 0.4
    du_min: Annotated[float, param("Most negative surge change per step.", "m/s", le=0.0)] = -0.2
    du_max: Annotated[float, param("Largest surge change per step.", "m/s", gt=0.0)] = 0.1
    dr_max: Annotated[float, param("Largest yaw-rate change per step.", "rad/s", gt=0.0)] = 0.15
    Q: Annotated[float, param("Weight of t_c at the predicted steps.", "1/s", ge=0.0)] = 10.0
    Qp: Annotated[float, param("Weight of t_c at the horizon's end.", "1/s", ge=0.0)] = 10.0
    R: Annotated[float, param("Weight of r^2.", "s^2/rad^2", ge=0.0)] = 0.1
    heading_weight: Annotated[float, param(
        "Heading cure weight w (a departure from the paper); 0 = the paper's formulation.",
        ge=0.0)] = 20.0
    no_reversing: Annotated[bool, param("Enforce t_c(end) <= t_c(now).")] = True
    solver: Annotated[Literal["sampled", "casadi"], param(
        "Exhaustive sampled search of the (u, r) box, or CasADi (gradient NLP).")] = "sampled"
    samples: Annotated[int, param(
        "Samples per axis of the (u, r) box for the sampled search (and its refinement).",
        ge=3, le=101)] = 9
    rescue_samples: Annotated[int, param(
        "Samples per axis of the rescue search: when the coarse and fine grids hold no feasible "
        "candidate, the whole box is searched again on this denser grid (a closer approximation "
        "of eq. 5's optimum, method page section 3); 0 = off, the search as it was before the "
        "rescue; else at least 3.", ge=0, le=101)] = 25
    fallback: Annotated[Literal["max-clearance", "least-violation"], param(
        "What a step takes when no candidate keeps the CBF: \"max-clearance\", the one whose "
        "lowest predicted h is highest (safety first: the most clearance it can keep over the "
        "horizon); or \"least-violation\", the one with the highest CBF margin (the chain before "
        "round 4: a slack on the decay condition, blind to how near the obstacle the rollout "
        "goes). The paper assumes eq. 5 is feasible (method page section 8).")] = "max-clearance"
    casadi_method: Annotated[Literal["sqpmethod", "ipopt"], param(
        "CasADi NLP solver: sqpmethod with qrqp, or Ipopt.")] = "sqpmethod"
    max_iter: Annotated[int, param("Iteration cap of the CasADi solver.", ge=1, le=1000)] = 20
    k_v: Annotated[float, param(
        "Moving-obstacle propagation gain (0.7 m/s reaches about 2x further ahead).",
        "s/m", ge=0.0)] = 1.43
    moving_prediction: Annotated[Literal["translate", "static"], param(
        "How predicted steps see the movers: \"static\" is the paper's eq. 5 (their field as it "
        "is at the step's start, for every predicted step); \"translate\" (default, a named "
        "cure) moves each mover's field by v t to predicted step t (method page section 7)."
    )] = "translate"
    fmm_order: Annotated[Literal[1, 2], param("Fast-marching order (1 or 2).")] = 2
    tc_inside: Annotated[Literal["continued", "masked"], param(
        "T_C at the known obstacle nodes: \"continued\" (default, a named cure) continues it "
        "from the water a few cells deep, rising inside, so the bilinear t_c has no ridge "
        "along the walls (planner/fields/arrival_time.py); \"masked\" gives them the "
        "unreachable value, as a plain masked march does (the paper defines T_C in the water "
        "only).")] = "continued"
    record_candidates: Annotated[bool, param(
        "Keep every sampled rollout and its feasibility in the step record (teaching view)."
    )] = False
    incremental_fields: Annotated[bool, param(
        "After a scan, re-march h near the new obstacle nodes and T_C in their shadow only "
        "(planner/fields/incremental.py; equal to the full recompute within 1 % of d_clip and "
        "0.5 % of T_C); false recomputes both on the whole map every scan.")] = True
    arrival_lazy: Annotated[Literal["on", "off"], param(
        "T_C re-marched lazily (planner/fields/incremental_tc.py): after a scan the march stops "
        "once T_C is final within the horizon's reach of the vehicle (plus the look-ups' "
        "stencil), the rest is resumed when the vehicle comes near it; \"off\" marches to the "
        "end every scan (eager). Where the planner reads it, lazy T_C is eager's "
        "(tests/planner/fields/test_lazy_arrival.py); every bundled world's trajectory and both "
        "long studies' rows are the same either way. Only with the sampled solver and "
        "`incremental_fields` (CasADi's interpolant reads the whole map: eager).")] = "on"
    kernel: Annotated[Literal["numba", "numpy"], param(
        "Candidate evaluation of the sampled search: the compiled kernel "
        "(planner/planners/_kernel.py, the default when numba is installed) or the numpy "
        "reference; both choose the same (u, r) at every step.")] = default_kernel()
    current_aware: Annotated[bool, param(
        "Add the water current at the vehicle (`Observation.current`) to every predicted step's "
        "velocity (extension); false: the naive planner that ignores the current.")] = True
    k_sigma: Annotated[float, param(
        "Barrier inflation for estimated moving obstacles (`sensing.track_movers`), in standard "
        "deviations of their predicted position (extension); 0 = off. Has no effect on obstacles "
        "whose velocity is given.", "sigma", ge=0.0)] = 2.0
    # a 3D world's (docs/depth.md); a 2D world does not read them
    w_samples: Annotated[int, param(
        "A 3D world: samples of the vertical speed w in the sampled search's box (and its "
        "rescue); the refinement takes 3.", ge=3, le=51)] = 5
    Rw: Annotated[float, param(
        "A 3D world: weight of w^2 (the paper's R on the yaw rate carried over to the heave).",
        "s^2/m^2", ge=0.0)] = 0.1

    def __post_init__(self) -> None:  # the checks across fields or of the installation
        if 0 < self.rescue_samples < 3:
            raise ValueError("planner.params.rescue_samples: must be 0 (off) or >= 3")
        if self.kernel == "numba" and find_spec("numba") is None:
            raise ValueError("planner.params.kernel: 'numba' needs numba installed "
                             "(pip install numba), or use 'numpy'")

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
