"""Noisy sonar (`sensing.noise`): the known map is an evidence map, so one false echo
does not wall off a channel and one miss does not open a wall; runs stay deterministic."""

import numpy as np

from planner.contract.scenario import load_scenario, parse_scenario
from planner.sensing.evidence import EvidenceMap
from planner.sensing.sonar import Sonar
from planner.sim.simulation import Simulation, World
from tests.helpers.worlds import open_map

SHAPE = (3, 3)
ALL = np.arange(9)


def test_one_false_echo_does_not_mark_a_node_occupied():
    ev = EvidenceMap(SHAPE)
    assert not ev.update(ALL, np.array([4])).any()
    assert not ev.update(ALL, np.array([], np.intp)).any()  # and a miss pulls it back
    assert not ev.update(ALL, np.array([4])).any()


def test_repeated_echoes_mark_a_node_and_one_miss_does_not_clear_it():
    ev = EvidenceMap(SHAPE)
    for _ in range(4):
        occ = ev.update(ALL, np.array([4]))
    assert occ.ravel().tolist() == [False] * 4 + [True] + [False] * 4
    assert ev.update(ALL, np.array([], np.intp))[1, 1]  # one miss: still a wall
    ev.update(ALL, np.array([], np.intp))
    assert ev.update(ALL, np.array([4]))[1, 1]  # an echo in between: still a wall
    for _ in range(3):
        occ = ev.update(ALL, np.array([], np.intp))
    assert not occ.any()  # three consecutive misses do clear it


CHANNEL = dict(
    map={"width": 40.0, "height": 30.0, "resolution": 0.5},
    start={"x": 3.0, "y": 15.0, "heading": 0.0},
    goal={"x": 37.0, "y": 15.0, "tolerance": 1.0},
    obstacles=[{"kind": "polygon", "points": [[10, 0], [30, 0], [30, 13.5], [10, 13.5]]},
               {"kind": "polygon", "points": [[10, 16.5], [30, 16.5], [30, 30], [10, 30]]}],
    simulation={"max_time": 100.0, "seed": 3},
)


def noisy(noise, **extra):
    return parse_scenario(open_map(**{**CHANNEL, **extra},
                                   sensing={"mode": "local", "noise": noise}))


def test_false_echoes_never_wall_off_a_3_m_channel():
    sc = noisy({"false_rate": 0.02, "miss_rate": 0.05, "range_sigma": 0.2})
    sim = Simulation(sc)
    X, Y = sim.world.grid.mesh()
    gap = (X > 10.5) & (X < 29.5) & (Y >= 14.0) & (Y <= 16.0)
    worst = 0
    while not sim.done:
        sim.step()
        # the planner's fields are built from the evidence map, as of this step
        assert np.array_equal(sim.sonar.known.occ, sim.sonar.evidence.occupied())
        assert sim.planner.fields.version == sim.sonar.known.version
        worst = max(worst, int((sim.sonar.known.occ & gap).sum()))
    m = sim.result().metrics
    assert m.reached and not m.collided, m
    assert worst <= 2, worst  # at 2 % false echoes a raw union would hold ~20 of 117 nodes


def test_a_wall_stays_known_despite_misses_and_range_noise():
    """A sonar held at (15, 15) scanning once a second, 5 % misses, 0.2 m range noise:
    the wall within range is known after a few scans and stays known (measured: 96 %
    after 8 scans, 98-99 % from 12 on)."""
    sc = noisy({"miss_rate": 0.05, "range_sigma": 0.2})
    w = World.build(sc)
    sonar = Sonar(w.cspace, w.cspace_movers, "local", 30.0, 1.0, sc.sensing.noise, 0)
    X, Y = w.grid.mesh()
    wall = w.cspace.occ
    near = wall & (np.hypot(X - 15.0, Y - 15.0) <= 25.0)
    fractions = []
    for k in range(20):
        sonar.scan(15.0, 15.0, float(k))
        fractions.append(sonar.known.occ[near].mean())
    assert min(fractions[10:]) > 0.95, fractions
    ex, ey = sonar.last_echoes.T  # the last scan's echoes, for the live view
    assert len(ex) > 0.9 * near.sum() and (np.hypot(ex - 15.0, ey - 15.0) <= 31.0).all()
    assert (sonar.known.occ & ~wall).sum() <= 2  # off-wall echoes do not pile up


def test_noisy_sonar_through_the_bundled_narrow_waterway():
    sc = load_scenario("narrow-waterway").with_changes(sensing={
        "mode": "local", "noise": {"range_sigma": 0.2, "bearing_sigma": 0.01,
                                   "miss_rate": 0.05, "false_rate": 0.001}})
    m = Simulation(sc).run().metrics
    assert m.reached and not m.collided, m


def _trajectory(sc):
    return Simulation(sc).run().trajectory.to_dict()


def test_same_file_and_seed_give_the_same_trajectory_noise_included():
    noise = {"range_sigma": 0.2, "bearing_sigma": 0.01, "miss_rate": 0.05,
             "false_rate": 0.005}
    sc = noisy(noise, obstacles=CHANNEL["obstacles"] + [
        {"kind": "circle", "center": [20, 28], "radius": 1.0, "velocity": [0.0, -0.5]}])
    sc = sc.with_changes(sensing={**sc.sensing.model_dump(), "track_movers": True},
                         environment={"current": {"kind": "uniform", "velocity": [0.1, 0.1]}})
    a, b = _trajectory(sc), _trajectory(sc)
    assert a == b
    other = sc.with_changes(simulation={**sc.simulation.model_dump(), "seed": 4})
    assert _trajectory(other) != a  # the noise really is drawn from the seed
