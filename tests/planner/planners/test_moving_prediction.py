"""`moving_prediction`: the paper's present-time field ("static", eq. 5) against the
movers translated with the prediction ("translate", the default cure)."""

import numpy as np
import pytest

from planner.contract.scenario import load_scenario
from planner.planners.base import ParamError, make_planner
from planner.sim.simulation import Simulation, run


def _cli_run(argv, capsys) -> dict:
    import json

    from planner.cli import main

    assert main(["run", "moving-obstacles", "--json", *argv]) == 0
    row = json.loads(capsys.readouterr().out)
    for timing in ("step_time_ms", "wall_time_s", "realtime_factor", "field_update_ms"):
        row.pop(timing, None)
    row.pop("params")  # the overrides asked for, not what the run did
    return row


def test_cli_run_equals_the_translate_switch(capsys):
    default = _cli_run([], capsys)
    assert default == _cli_run(["--param", "moving_prediction=translate"], capsys)
    assert default["reached"] and not default["collided"]
    static = _cli_run(["--param", "moving_prediction=static"], capsys)
    assert static["reached"] and not static["collided"]
    assert static["min_clearance"] != default["min_clearance"]


def test_default_is_translate_and_run_equals_the_explicit_switch():
    sc = load_scenario("moving-obstacles")
    default = run(sc)
    explicit = run(sc, params={"moving_prediction": "translate"})
    assert default.metrics.to_dict()["min_clearance"] == explicit.metrics.to_dict()["min_clearance"]
    assert default.trajectory.to_dict() == explicit.trajectory.to_dict()


@pytest.mark.parametrize("mode", ["static", "translate"])
def test_both_predictions_reach_the_goal_on_moving_obstacles(mode):
    m = run(load_scenario("moving-obstacles"), params={"moving_prediction": mode}).metrics
    assert m.reached and not m.collided
    assert m.min_clearance > 0.1


def test_translation_keeps_more_clearance_than_the_present_time_field():
    sc = load_scenario("moving-obstacles")
    static = run(sc, params={"moving_prediction": "static"}).metrics.min_clearance
    translate = run(sc, params={"moving_prediction": "translate"}).metrics.min_clearance
    assert translate > static + 0.5  # measured 1.26 m against 0.26 m


@pytest.mark.parametrize("solver", ["sampled", "casadi"])
@pytest.mark.parametrize("planner", ["mpc-fmcbf", "mpc-apfcbf", "mpc-dc"])
def test_static_prediction_looks_movers_up_at_the_steps_start(planner, solver):
    """Every returned solution's CBF margin, recomputed with the movers frozen at the
    step's start, matches the planner's own; with translation it does not."""
    sc = load_scenario("moving-obstacles")
    sim = Simulation(sc, planner, {"moving_prediction": "static", "solver": solver})
    seen_movers = 0
    while not sim.done and sim.t < 30:
        rec = sim.step()
        pl = sim.planner
        p = pl.params
        if not pl.barrier.movers or rec.decision.fallback is not None:
            continue
        pred = rec.decision.predicted
        frozen = pl.barrier.evaluate(pred[:, 0], pred[:, 1], rec.t)
        moved = pl.barrier.evaluate(pred[:, 0], pred[:, 1], rec.t + p.dt * np.arange(p.horizon + 1))
        margin = (frozen[1:] - (1 - p.gamma) * frozen[:-1]).min()
        assert margin == pytest.approx(rec.decision.cbf_margin, abs=1e-9)
        if not np.allclose(frozen, moved):
            seen_movers += 1
    assert seen_movers > 10


def test_an_unknown_prediction_mode_is_refused_by_name():
    from planner.planners.base import WorldSpec
    from planner.sim.simulation import World

    w = World.build(load_scenario("moving-obstacles"))
    spec = WorldSpec(w.grid, (97.0, 98.0), 1.0, 100.0, 100.0)
    with pytest.raises(ParamError, match="moving_prediction"):
        make_planner("mpc-fmcbf", {"moving_prediction": "predict"}, spec)
