"""Safety invariants of the controller, as properties (hypothesis) and a short seeded fuzz run: no command outside
the joint limits or the workspace for any decision sequence, the e-stop always latches, malformed decisions are
refused, and the input watchdog stops and disarms when the recognizer goes silent."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_robot_helpers import decision, make_controller, run

from dmp_recognition.robot.model import EVENT_ABORTED, EVENT_REFUSED, EVENT_STARTED, DecisionInput

_spec = importlib.util.spec_from_file_location(
    "fuzz_controller", Path(__file__).resolve().parents[1] / "bench" / "fuzz_controller.py"
)
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.45, 0.17, -0.17, 1.15, 1e6]))
positions = st.one_of(
    st.none(),
    st.tuples(floats, floats, floats),
    st.tuples(st.floats(0.0, 1.0), st.floats(-0.5, 0.5), st.floats(0.5, 1.5)),
)
decisions = st.builds(
    DecisionInput,
    st.sampled_from(["R", "D", "L", "", "Q"]),
    st.sampled_from(["LO", "RO", "X"]),
    positions,
    st.sampled_from(["world", "", "map"]),
    st.integers(0, 2**31),
)
actions = st.lists(
    st.one_of(
        decisions.map(lambda d: ("decide", d)),
        st.floats(0.001, 0.5).map(lambda dt: ("tick", dt)),
        st.just(("estop", None)),
        st.just(("reset_arm", None)),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actions)
def test_no_command_outside_limits_or_workspace_and_the_estop_latches(seq):
    ctl, clock = make_controller()
    chk = fuzz.Checker(ctl)
    try:
        for kind, arg in seq:
            if kind == "decide":
                ev = ctl.on_decision(arg)
                assert ev.kind in (EVENT_STARTED, EVENT_REFUSED)
            elif kind == "tick":
                run(ctl, clock, arg)
            elif kind == "estop":
                ctl.estop("property")
                assert ctl.estop_state.active and not ctl.armed and not ctl.executor.busy
                n = len(ctl.backend.command_log.entries("sent"))
                ev = ctl.on_decision(decision("R", "LO"))  # latched: refused, nothing sent
                run(ctl, clock, 0.2)
                assert ev.kind == EVENT_REFUSED and "e-stop latched" in ev.reason
                assert ctl.estop_state.active
                sent = ctl.backend.command_log.entries("sent")[n:]
                assert all(e.text.startswith(("stop", "raw")) or e.target == "face" for e in sent)
            else:
                ctl.reset()
                ctl.arm()
        assert chk.violations == []
        assert all(j.limit_hits == 0 for j in ctl.backend._joints.values())
    finally:
        ctl.close()


@settings(max_examples=40, deadline=None)
@given(st.tuples(floats, floats, floats))
def test_a_reaction_starts_only_for_a_target_inside_the_workspace(pos):
    ctl, _ = make_controller()
    try:
        ev = ctl.on_decision(DecisionInput("R", "LO", pos, "world", 1))
        lo, hi = ctl.reactions.gaze_workspace
        if ev.kind == EVENT_STARTED:
            p = np.asarray(ev.target_point)
            assert np.all(p >= lo) and np.all(p <= hi)
            if all(math.isfinite(v) for v in pos):
                np.testing.assert_allclose(p, ctl.reactions.transform.world_to_root(pos))
        else:
            assert "workspace" in ev.reason or "outside allowed" in ev.reason, ev.reason
    finally:
        ctl.close()


def test_far_object_is_refused_even_without_a_gaze_controller():
    ctl, _ = make_controller()
    try:
        assert not ctl.backend.has_gaze_controller  # the mock turns the neck joints
        n = len(ctl.backend.command_log.entries("sent"))
        ev = ctl.on_decision(decision("R", "LO", position=(1e6, 0.17, 1.15)))
        assert ev.kind == EVENT_REFUSED and "outside the workspace" in ev.reason
        assert ctl.backend.command_log.entries("sent")[n:] == []
        ev = ctl.on_decision(decision("R", "LO", position=(0.45, 50.0, 1.15)))
        assert ev.kind == EVENT_REFUSED and "outside the workspace" in ev.reason
        assert ctl.on_decision(decision("R", "LO")).kind == EVENT_STARTED
    finally:
        ctl.close()


def test_malformed_decisions_are_refused_with_a_reason():
    ctl, _ = make_controller()
    try:
        for bad in (
            None,
            "R LO",
            DecisionInput(None, "LO"),
            DecisionInput("R", "LO", (1.0, 2.0)),
            DecisionInput("R", "LO", ("a", 1.0, 2.0)),
            DecisionInput("R", "LO", episode=1.5),
            DecisionInput("R", "LO", frame_id=7),
            DecisionInput("R" * 100, "LO"),
        ):
            ev = ctl.on_decision(bad)
            assert ev.kind == EVENT_REFUSED and ev.reason.startswith("malformed decision:"), ev.reason
        assert not ctl.executor.busy
    finally:
        ctl.close()


def test_input_watchdog_stops_and_disarms_when_the_recognizer_goes_silent():
    ctl, clock = make_controller({"controller": {"input_timeout": 1.0}})
    try:
        assert ctl.armed
        run(ctl, clock, 3.0)
        assert ctl.armed  # nothing heard since arming: no decision was expected yet
        for _ in range(20):  # the recognizer's signals at 10 Hz
            ctl.feed_input()
            run(ctl, clock, 0.1)
        assert ctl.armed
        assert ctl.on_decision(decision("L", "RO")).kind == EVENT_STARTED
        run(ctl, clock, 0.9)
        assert ctl.armed and ctl.executor.busy
        run(ctl, clock, 0.3)  # silent for > 1 s
        assert not ctl.armed and not ctl.executor.busy
        assert ctl.input_watchdog_trips == 1 and "input watchdog" in ctl.arm_message
        assert any(e.kind == EVENT_ABORTED and "input watchdog" in e.reason for e in ctl.events)
        run(ctl, clock, 0.2)  # the stop decelerates to rest
        stopped = np.concatenate([ctl.backend.velocities(p) for p in ctl.backend.parts()])
        assert np.allclose(stopped, 0.0)
        assert ctl.status()["input_watchdog_trips"] == 1
    finally:
        ctl.close()


def test_input_watchdog_off_by_default():
    ctl, clock = make_controller()
    try:
        ctl.feed_input()
        run(ctl, clock, 5.0)
        assert ctl.armed and ctl.input_watchdog_trips == 0
    finally:
        ctl.close()


def test_short_seeded_fuzz_run_of_the_decision_input():
    res = fuzz.run(inputs=3000, seconds=20.0, seed=1)
    assert res["inputs"] >= 500
    assert res["crashes"] == 0, res["first_crash"]
    assert res["violations"] == 0, res["first_violation"]
    assert res["hangs"] == 0 and res["limit_hits"] == 0
