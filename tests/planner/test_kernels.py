"""The reference code of the numba kernels (the same modules run by Python) gives the
compiled kernels' results to the bit, and a run that switches from one to the other
mid-way is the same run."""

from __future__ import annotations

import json
import sys
import types

import numba  # noqa: F401  (numba fixes its cache folder at import: the NUMBA_CACHE_DIR
import numpy as np  # set below only moves the stamps, never numba's compiled kernels)
import pytest

from planner import kernels
from planner.contract.scenario import load_scenario
from planner.sim.simulation import Simulation, run
from tests.helpers.golden import GOLDEN, digest

STORED = json.loads(GOLDEN.read_text())


@pytest.fixture
def restore_mode():
    before = kernels.mode()
    yield
    kernels.set_mode(before)


def test_a_reference_copy_is_plain_python_and_leaves_the_compiled_modules_alone():
    import planner.fields._fmm_kernel as compiled

    ref = kernels.reference("planner.fields._fmm_kernel")
    assert ref is not compiled
    assert isinstance(ref.remarch_work, types.FunctionType)  # not a numba dispatcher
    assert not isinstance(compiled.remarch_work, types.FunctionType)
    assert sys.modules["planner.fields._fmm_kernel"] is compiled
    import planner.fields as pkg

    assert pkg._fmm_kernel is compiled
    heap = kernels.reference("planner.fields._heap")  # loaded with it, a copy too
    assert isinstance(heap.push, types.FunctionType)


def test_the_reference_run_is_the_compiled_run_to_the_bit(restore_mode):
    kernels.set_mode("reference")
    assert kernels.ready_groups() == []
    assert digest(run(load_scenario("convergence"))) == STORED["convergence/mpc-fmcbf"]


def test_a_run_that_switches_to_the_compiled_kernels_midway_is_the_same_run(
        restore_mode, tmp_path, monkeypatch):
    """when-ready: no stamp, the reference; the stamps appear after 60 steps (the
    compile child finished), the compiled kernels from the next look-up on."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # where the stamps are looked for
    monkeypatch.setattr(kernels, "RECHECK_S", 0.0)
    kernels.set_mode("when-ready")
    sim = Simulation(load_scenario("convergence"))
    for _ in range(60):
        sim.step()
    assert kernels.ready_groups() == []
    for g in kernels.GROUPS:
        kernels.stamp_path(g).write_text("test\n")
    assert kernels.ready_groups() == list(kernels.GROUPS)
    while not sim.done:
        sim.step()
    assert digest(sim.result()) == STORED["convergence/mpc-fmcbf"]


def test_the_fields_reference_equals_the_compiled_fields_over_a_scan_sequence(restore_mode):
    """h and T_C (eager and lazy) after every scan of a real run's known map, to the bit."""
    from planner.fields.arrival_time import goal_phi
    from planner.fields.incremental import IncrementalBarrier
    from planner.fields.incremental_tc import IncrementalArrival

    sc = load_scenario("narrow-waterway")
    sim = Simulation(sc)
    maps = []
    while len(maps) < 6 and not sim.done:
        v = sim.sonar.known.version
        sim.step()
        if sim.sonar.known.version != v:
            k = sim.sonar.known
            maps.append((k.occ.copy(), k.raster.sd, (sim.state.x, sim.state.y)))
    grid = sim.world.grid
    goal = (sc.goal.x, sc.goal.y)
    phi = goal_phi(grid, goal)[0]

    def fields(mode):
        kernels.set_mode(mode)
        h, t, lazy = (IncrementalBarrier(grid), IncrementalArrival(grid, goal, phi),
                      IncrementalArrival(grid, goal, phi, lazy=True))
        out = []
        for occ, sd, (x, y) in maps:
            out.append((h.update(occ, sd).h.copy(), t.update(occ).T.copy(),
                        lazy.update(occ, at=(x, y, 8.0)).T.copy()))
        out.append(lazy.completed().T.copy())
        return out

    compiled, reference = fields("compiled"), fields("reference")
    for a, b in zip(compiled, reference, strict=True):
        for x, y in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple)
                        else (b,), strict=True):
            assert np.array_equal(x, y, equal_nan=True)
