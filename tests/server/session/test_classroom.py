"""Classes without a browser: join by code, the teacher's world sent to every student,
each student's finished runs on the board with the parameters they changed; share
links fork a world."""

from __future__ import annotations

import pytest

from planner.contract.scenario import load_scenario, parse_scenario
from server.session.classroom import CODE_LENGTH, ClassError, Classroom, clean_name
from server.session.manager import SessionManager
from server.session.shares import ShareError, Shares
from tests.helpers.rest import tiny


@pytest.fixture
def mgr():
    m = SessionManager(parse_scenario(tiny()), max_sessions=8)
    yield m
    m.stop()


def _run_to_end(session, limit=2000):
    for _ in range(limit):
        if all(r.over for r in session.runs.runs):
            return
        session.runs.step_once()
    raise AssertionError("the run did not end")


def test_students_join_by_code_and_their_finished_runs_reach_the_board(mgr):
    room = Classroom()
    teacher = mgr.create()
    c = room.create(teacher.id)
    assert len(c.code) == CODE_LENGTH and c.code.isupper()
    ann, bob = mgr.create(), mgr.create()
    room.join(c.code.lower(), ann, "Ann")  # the code is read case-insensitively
    room.join(c.code, bob, "  Bob\x00 ")
    ann.runs.set_params({"gamma": 0.2})
    bob.runs.set_compare(["mpc-dc"])
    _run_to_end(ann)
    _run_to_end(bob)
    rows = room.runs(c.code)
    got = sorted((r["student"], r["planner"]) for r in rows)
    assert got == [("Ann", "mpc-fmcbf"), ("Bob", "mpc-dc"), ("Bob", "mpc-fmcbf")]
    ann_row = next(r for r in rows if r["student"] == "Ann")
    assert ann_row["params"] == {"gamma": 0.2}  # only what differs from the defaults
    assert ann_row["status"] == "reached" and ann_row["travel_time"] > 0
    assert ann_row["min_clearance"] == pytest.approx(ann.runs.main.sim.min_clearance, abs=1e-4)
    assert all(r["params"] == {} for r in rows if r["student"] == "Bob")
    assert [r["seq"] for r in rows] == sorted(r["seq"] for r in rows)
    assert room.runs(c.code, since=rows[-1]["seq"]) == []
    assert room.summary(c.code)["students"] == ["Ann", "Bob"]


def test_the_teacher_sends_a_world_to_every_student(mgr):
    room = Classroom()
    teacher = mgr.create()
    c = room.create(teacher.id)
    ann = mgr.create()
    room.join(c.code, ann, "Ann")
    ann.runs.step_once()
    world = load_scenario("convergence")
    with pytest.raises(ClassError):
        room.send_world(c.code, "not-the-key", world)
    assert ann.world.scenario.name == "tiny"
    assert room.send_world(c.code, c.key, world) == 1
    assert ann.world.scenario.name == "convergence" and ann.runs.main.sim.k == 0
    late = mgr.create()
    room.join(c.code, late, "Late")  # a student who joins later gets it too
    assert late.world.scenario.name == "convergence"
    assert ann.world.undo() and ann.world.scenario.name == "tiny"  # undoable there
    room.leave(ann.id)
    assert room.send_world(c.code, c.key, load_scenario("coastal")) == 1
    assert ann.world.scenario.name == "tiny"


def test_unknown_codes_and_names():
    room = Classroom(max_classes=1)
    with pytest.raises(ClassError) as exc:
        room.get("NOPE1")
    assert "no class 'NOPE1'" in str(exc.value)
    room.create()
    with pytest.raises(ClassError):
        room.create()
    assert clean_name("", "student 3") == "student 3"
    assert len(clean_name("x" * 100, "s")) == 40


def test_a_share_link_forks_the_world(mgr):
    shares = Shares(max_shares=2)
    a = mgr.create()
    a.world.add_obstacle({"kind": "circle", "center": [15.0, 5.0], "radius": 1.0})
    token = shares.put(a.world.scenario)
    b = mgr.create(shares.get(token), trusted=True)
    assert b.world.dumps() == a.world.dumps()
    b.world.move_obstacle(1, 1.0, 0.0)  # the copy is the recipient's own
    assert b.world.dumps() != a.world.dumps()
    shares.put(a.world.scenario)
    shares.put(a.world.scenario)  # a third link drops the oldest
    with pytest.raises(ShareError):
        shares.get(token)
