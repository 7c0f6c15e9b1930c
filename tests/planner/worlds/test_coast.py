"""Real coastlines: planner.worlds.coast and `auv-sandbox import-coast`.

The GSHHG mask loads once per test process (about 10 s); every test that needs it goes
through `coast.landmask()`, whose cache they share.
"""

from __future__ import annotations

import functools
import json
import sys

import numpy as np
import pytest

from planner.cli import main
from planner.contract.scenario import load_scenario
from planner.sim.simulation import run
from planner.worlds import coast
from planner.worlds.coast import BBox, CoastError, CoastExtraMissing, import_coast

KORNATI = "15.0,43.5,15.7,44.1"
SAHARA = "20.0,20.0,20.5,20.5"


@pytest.fixture(scope="session")
def gshhg():
    pytest.importorskip("roaring_landmask")
    return coast.landmask()


# -- without the mask ---------------------------------------------------------------------
@pytest.mark.parametrize("spec, needle", [
    ("15,43.5,15.7", "four numbers"),
    ("a,b,c,d", "WEST,SOUTH,EAST,NORTH"),
    ("15.7,43.5,15.0,44.1", "west (15.7) must be less than east"),
    ("15.0,44.1,15.7,43.5", "south (44.1) must be less than north"),
    ("15.0,43.5,15.7,95", "latitudes must lie in [-90, 90]"),
    ("170,0,190,1", "longitudes must lie in [-180, 180]"),
    ("0,0,30,10", "at most 20 degrees"),
])
def test_invalid_box_is_refused_naming_bbox(spec, needle, capsys):
    with pytest.raises(CoastError) as exc:
        BBox.parse(spec)
    assert exc.value.field == "bbox" and needle in exc.value.message
    assert main(["import-coast", "--bbox", spec]) == 2
    err = capsys.readouterr().err
    assert "--bbox:" in err and needle in err and "Traceback" not in err


@pytest.mark.parametrize("kw, field", [
    ({"size": -5}, "size"), ({"resolution": 0}, "resolution"),
    ({"size": 4000, "resolution": 0.5}, "resolution"), ({"cell": 60.0}, "cell"),
    ({"sensing": "sonar"}, "sensing"),
])
def test_bad_sizes_are_refused_before_the_mask_loads(kw, field, monkeypatch):
    def no_mask(progress=None):
        raise AssertionError("the mask must not load for bad input")

    monkeypatch.setattr(coast, "landmask", no_mask)
    with pytest.raises(CoastError) as exc:
        import_coast(KORNATI, **kw)
    assert exc.value.field == field


def test_missing_extra_says_how_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "roaring_landmask", None)  # import raises ImportError
    with pytest.raises(CoastExtraMissing) as exc:
        import_coast(KORNATI)
    assert isinstance(exc.value, ValueError)
    assert "pip install 'auv-sandbox[coast]'" in str(exc.value)
    assert main(["import-coast", "--bbox", KORNATI]) == 2
    err = capsys.readouterr().err
    assert "roaring-landmask" in err and "pip install 'auv-sandbox[coast]'" in err
    assert "Traceback" not in err


class FakeMask:
    """Land west of 15.3 E and in a disc around (15.5 E, 43.8 N)."""

    def contains_many(self, lon, lat):
        return (lon < 15.3) | (np.hypot(lon - 15.5, lat - 43.8) < 0.08)


def test_progress_is_reported_while_the_mask_loads(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "roaring_landmask", type(sys)("roaring_landmask"))
    monkeypatch.setattr(coast, "_load", functools.lru_cache(maxsize=1)(FakeMask))
    stages: list[str] = []
    sc = import_coast(KORNATI, progress=stages.append)
    assert stages[0].startswith("loading the GSHHG land mask")
    assert stages[1].startswith("land mask loaded in")
    assert any(s.startswith("sampling 100 x 100 cells") for s in stages)
    rows = sc.obstacles[0].rows
    assert rows[0].startswith("#" * 42) and rows[0].endswith(".")  # 15.3 E is 3/7 of the way
    # the CLI prints the stages on stderr and the scenario on stdout
    monkeypatch.setattr(coast, "_load", functools.lru_cache(maxsize=1)(FakeMask))
    assert main(["import-coast", "--bbox", KORNATI]) == 0
    out = capsys.readouterr()
    assert "loading the GSHHG land mask" in out.err and "sampling" in out.err
    assert json.loads(out.out)["name"] == "coast"


def test_picked_start_and_goal_are_far_apart_in_open_water():
    land = np.zeros((60, 60), bool)
    land[10:50, 28:32] = True  # a wall: the far pair goes round it
    ends = coast.pick_endpoints(land, 1.0, None, None, clearance=2.0)
    clear = coast.clearance_cells(land, 1.0)
    for p in (ends.start, ends.goal):
        i, j = coast._cell_of(p, 60, 1.0)
        assert clear[i, j] >= 2.0
    assert ends.route > 80.0


def test_no_connected_pair_and_given_points_on_land():
    land = np.ones((40, 40), bool)
    land[5:9, 5:9] = False  # one small pond
    with pytest.raises(CoastError, match="no open water"):
        coast.pick_endpoints(land, 1.0, None, None, clearance=2.0)
    land[2:12, 2:12] = False  # a bigger pond: open water, but no pair 10 m apart
    with pytest.raises(CoastError, match="at least 10 m apart"):
        coast.pick_endpoints(land, 1.0, None, None, clearance=2.0)
    with pytest.raises(CoastError) as exc:
        coast.pick_endpoints(land, 1.0, (30.0, 30.0), None, clearance=2.0)
    assert exc.value.field == "start" and "on land" in exc.value.message
    land[30:38, 30:38] = False  # a second pond
    with pytest.raises(CoastError, match="not joined by water"):
        coast.pick_endpoints(land, 1.0, (5.0, 34.0), (34.0, 5.0), clearance=2.0)


# -- with the GSHHG mask --------------------------------------------------------------------
def test_box_with_no_water_exits_2(gshhg, capsys):
    assert main(["import-coast", "--bbox", SAHARA]) == 2
    err = capsys.readouterr().err
    assert "--bbox: the box has no water" in err and "Traceback" not in err


def test_kornati_world_validates_and_mpc_fmcbf_solves_it(gshhg, tmp_path, capsys):
    out = tmp_path / "kornati.json"
    assert main(["import-coast", "--bbox", KORNATI, "--out", str(out)]) == 0
    sc = load_scenario(out)  # validates
    assert "GSHHG" in sc.description and "15 E - 15.7 E, 43.5 N - 44.1 N" in sc.description
    assert sc.metadata["bbox"] == [15.0, 43.5, 15.7, 44.1]
    assert sc.sensing.mode == "local" and sc.map.width == 100.0
    assert main(["validate", str(out)]) == 0
    m = run(sc).metrics
    assert m.reached and not m.collided, m
    assert m.min_clearance > 0.05
