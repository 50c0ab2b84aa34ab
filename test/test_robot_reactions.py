"""Reactions on the mock iCub with a simulated clock: the 6 decision classes, e-stop, limits, preemption, arming,
watchdog, ownership, manual trajectories and state publication."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_robot_helpers import all_velocities, decision, make_controller, run

from dmp_recognition.robot.config import load_config
from dmp_recognition.robot.errors import ActuatorBusy, CommandRefused, EStopLatched, LimitViolation, NotArmed
from dmp_recognition.robot.model import (
    EVENT_ABORTED,
    EVENT_DONE,
    EVENT_PREEMPTED,
    EVENT_REFUSED,
    EVENT_STARTED,
    EVENT_STEP,
)

CLASSES = [(b, o) for o in ("LO", "RO") for b in ("R", "D", "L")]
# Paper section 6: the hand goes to the side opposite to the actor's approach. Actor and robot face each other:
# R (actor's right = robot's left side) -> robot's right side; L -> robot's left side; D -> the robot's near side.
EXPECTED_SIDE = {"R": "robot_right", "L": "robot_left", "D": "near"}


def _moves(ctl, part):
    return [
        np.array([float(x) for x in e.text.split()[1:]])
        for e in ctl.backend.command_log.entries("sent", part)
        if e.text.startswith("move")
    ]


@pytest.mark.parametrize("behaviour,obj", CLASSES)
def test_each_class_produces_face_gaze_arm_keyframes_in_order_within_limits(behaviour, obj):
    ctl, clock = make_controller()
    lib = ctl.reactions
    reached = {}

    def on_event(e):  # arm posture reached when the next waited step starts
        if e.kind == EVENT_STEP and e.step == "hold":
            reached["arm"] = ctl.backend.positions("right_arm")
            reached["head"] = ctl.backend.positions("head")

    ctl.add_event_listener(on_event)
    ev = ctl.on_decision(decision(behaviour, obj))
    assert ev.kind == EVENT_STARTED, ev.reason
    # the first commands left at once, in order: eyebrows, blink, head, arm
    first = [(e.target, e.text) for e in ctl.backend.command_log.entries("sent")]
    assert first[:3] == [("face", "set leb sur"), ("face", "set reb sur"), ("face", "raw S24")]
    assert [t for t, _ in first[3:5]] == ["head", "right_arm"]
    run(ctl, clock, 12.0, until=lambda: not ctl.executor.busy)
    kinds = [e.kind for e in ctl.events]
    assert kinds[0] == EVENT_STARTED and kinds[-1] == EVENT_DONE, [e.reason for e in ctl.events]
    steps = [e.step for e in ctl.events if e.kind == EVENT_STEP]
    gesture = lib.gestures[obj][EXPECTED_SIDE[behaviour]]
    assert all(EXPECTED_SIDE[behaviour] in g or g == "arm_RO_lift" for g in gesture)
    assert steps == (
        ["surprise", "blink", "look_at_object"]
        + [f"counter_action:{g}" for g in gesture]
        + ["hold", "arm_home", "head_home", "neutral"]
    )
    # gaze: toward the object, LO on the robot's right (negative yaw with yaw_sign +1), RO on its left
    look = next(e for e in ctl.events if e.step == "look_at_object")
    yaw = look.targets_deg[look.joint_names.index("neck_yaw")]
    assert (yaw < -10) if obj == "LO" else (yaw > 10)
    np.testing.assert_allclose(reached["head"][2], yaw, atol=0.5)
    assert look.target_point[0] < 0  # in front of the robot: negative x in the root frame
    # arm: the last gesture keyframe was reached before the hold
    last = lib.postures[gesture[-1]]
    spec = ctl.backend.spec("right_arm")
    for j, v in last.joints.items():
        assert reached["arm"][spec.index(j)] == pytest.approx(v, abs=0.5), j
    # every commanded target within the allowed ranges; the mock never hit a mechanical limit
    for part in ("head", "right_arm"):
        for t in _moves(ctl, part):
            assert np.all(t >= ctl.limits.lower(part) - 1e-6) and np.all(t <= ctl.limits.upper(part) + 1e-6)
        assert ctl.backend.limit_hits(part) == 0
    # face: eyebrows raised, one blink of the configured length, back to neutral, eyes open
    hist = ctl.backend.face_history
    closed = next(t for t, p, v in hist if v == "S24")
    opened = next(t for t, p, v in hist if v == "S48")
    assert opened - closed == pytest.approx(lib.blink_closed_time, abs=0.011)
    face = ctl.backend.face_state()
    assert face.eyelids_open and face.blinks == 1 and face.left_eyebrow == "neu" == face.right_eyebrow
    np.testing.assert_allclose(
        ctl.backend.positions("right_arm")[:7], [lib.postures["arm_home"].joints[j] for j in spec.joints[:7]], atol=0.5
    )


def test_estop_mid_reaction_stops_every_joint_within_100ms_of_simulated_time():
    ctl, clock = make_controller()
    ctl.on_decision(decision("L", "RO"))
    run(ctl, clock, 0.3)
    assert np.max(np.abs(all_velocities(ctl))) > 5.0  # head and arm are moving
    t_stop = clock.now()
    ctl.estop("test")
    stopped_at = None
    for _ in range(300):
        clock.advance(0.001)
        ctl.tick()
        if np.all(all_velocities(ctl) == 0.0):
            stopped_at = clock.now()
            break
    assert stopped_at is not None and stopped_at - t_stop <= 0.100
    frozen = {p: ctl.backend.positions(p) for p in ctl.backend.parts()}
    run(ctl, clock, 2.0)
    for p in ctl.backend.parts():
        np.testing.assert_array_equal(ctl.backend.positions(p), frozen[p])
    assert any(e.kind == EVENT_ABORTED and "e-stop" in e.reason for e in ctl.events)
    # latched: decisions and manual commands refused, arming refused until reset
    n_sent = len(ctl.backend.command_log.entries("sent"))
    assert ctl.on_decision(decision("R", "LO", 2)).kind == EVENT_REFUSED
    with pytest.raises(EStopLatched):
        ctl.command_trajectory("head", ["neck_yaw"], [([5.0], 1.0)])
    with pytest.raises(EStopLatched):
        ctl.arm()
    assert len(ctl.backend.command_log.entries("sent")) == n_sent
    ctl.reset()
    assert ctl.on_decision(decision("R", "LO", 3)).kind == EVENT_REFUSED  # reset leaves it disarmed
    ctl.arm()
    assert ctl.on_decision(decision("R", "LO", 4)).kind == EVENT_STARTED


def _reactions_with(change):
    r = copy.deepcopy(load_config()["_reactions"])
    change(r)
    return r


def test_out_of_envelope_keyframe_is_refused_with_reason_and_nothing_is_sent():
    def change(r):
        r["postures"]["arm_LO_robot_right"]["joints"]["r_shoulder_pitch"] = -90.0  # envelope is [-80, 0]

    ctl, clock = make_controller(reactions=_reactions_with(change))
    ev = ctl.on_decision(decision("R", "LO"))
    assert ev.kind == EVENT_REFUSED
    assert "r_shoulder_pitch" in ev.reason and "-90.00" in ev.reason and "[-80.00, 0.00]" in ev.reason
    assert ctl.backend.command_log.entries("sent") == []
    assert not ctl.executor.busy
    # the other classes still react
    assert ctl.on_decision(decision("L", "LO", 2)).kind == EVENT_STARTED


def test_direct_targets_and_speeds_outside_limits_are_refused_never_sent():
    ctl, _ = make_controller()
    n = ctl.backend.spec("head").n
    before = len(ctl.backend.command_log.entries("sent"))
    target = np.zeros(n)
    target[2] = 50.0  # neck_yaw envelope [-45, 45]
    with pytest.raises(LimitViolation, match="neck_yaw: target 50.00"):
        ctl.move("head", target, np.full(n, 10.0), "manual")
    target[2] = 10.0
    target[5] = 10.0
    with pytest.raises(LimitViolation, match="speed 150.00 deg/s above limit 100.00"):
        ctl.move("head", target, np.full(n, 150.0), "manual")
    with pytest.raises(LimitViolation, match="not a finite number"):
        ctl.move("head", np.full(n, np.nan), np.full(n, 10.0), "manual")
    assert len(ctl.backend.command_log.entries("sent")) == before
    assert ctl.refusals == 3


def test_manual_trajectory_checked_then_executed():
    ctl, clock = make_controller()
    with pytest.raises(LimitViolation, match="point 1: head.neck_pitch"):
        ctl.command_trajectory("head", ["neck_pitch"], [([10.0], 1.0), ([-35.0], 2.0)])
    with pytest.raises(LimitViolation, match="speed"):
        ctl.command_trajectory("head", ["neck_yaw"], [([40.0], 0.1)])  # 400 deg/s
    with pytest.raises(CommandRefused, match="has no joint 'nek_yaw'"):
        ctl.command_trajectory("head", ["nek_yaw"], [([10.0], 1.0)])
    with pytest.raises(CommandRefused, match="time_from_start"):
        ctl.command_trajectory("head", ["neck_yaw"], [([10.0], 1.0), ([20.0], 0.5)])
    assert [e for e in ctl.backend.command_log.entries("sent") if e.target == "head"] == []
    assert sum(e.kind == EVENT_REFUSED for e in ctl.events) == 4
    ctl.command_trajectory("head", ["neck_yaw", "neck_pitch"], [([10.0, -5.0], 1.0), ([-20.0, 5.0], 2.0)])
    run(ctl, clock, 1.0)
    assert ctl.backend.positions("head")[2] == pytest.approx(10.0, abs=0.2)
    run(ctl, clock, 1.5)
    np.testing.assert_allclose(ctl.backend.positions("head")[[2, 0]], [-20.0, 5.0], atol=0.2)
    assert ctl.ownership.owner("head") is None
    assert ctl.events[-1].kind == EVENT_DONE and ctl.events[-1].step_kind == "manual"


def test_one_owner_per_actuator_between_reaction_and_manual_commands():
    ctl, clock = make_controller()
    ctl.command_trajectory("right_arm", ["r_elbow"], [([60.0], 2.0)])
    ev = ctl.on_decision(decision("R", "LO"))
    assert ev.kind == EVENT_REFUSED and "right_arm is owned by manual" in ev.reason
    run(ctl, clock, 2.5)
    assert ctl.on_decision(decision("R", "LO", 2)).kind == EVENT_STARTED
    with pytest.raises(ActuatorBusy, match="owned by reaction"):
        ctl.command_trajectory("head", ["neck_yaw"], [([5.0], 1.0)])


def test_blinker_is_paused_around_the_scripted_blink():
    ctl, clock = make_controller({"blinker": {"enabled": True, "min_interval": 0.3, "max_interval": 0.4, "seed": 1}})
    run(ctl, clock, 1.0)
    assert ctl.blinker.blinks >= 2  # it blinks on its own
    assert ctl.ownership.owner("eyelids") == "blinker"
    log = ctl.backend.command_log
    log.clear()
    ctl.on_decision(decision("D", "LO"))
    assert ctl.ownership.owner("eyelids") == "reaction" and ctl.blinker.paused
    run(ctl, clock, 0.2)
    codes = [e.text for e in log.entries("sent", "face") if e.text.startswith("raw S")]
    assert codes[:2] == ["raw S24", "raw S48"]  # nobody else touched the eyelids during the blink
    assert ctl.ownership.owner("eyelids") == "blinker" and not ctl.blinker.paused
    run(ctl, clock, 1.0)
    assert len([e for e in log.entries("sent", "face") if e.text.startswith("raw S")]) > 2  # blinking again


def test_preempt_policy_stops_safely_and_starts_the_new_reaction():
    ctl, clock = make_controller()
    ctl.on_decision(decision("R", "LO", 1))
    run(ctl, clock, 0.05)  # eyelids closed, arm moving
    assert not ctl.backend.face_state().eyelids_open
    dup = ctl.on_decision(decision("R", "LO", 1))
    assert dup.kind == EVENT_REFUSED and "duplicate" in dup.reason
    ev = ctl.on_decision(decision("L", "RO", 2))
    assert ev.kind == EVENT_STARTED and ev.reaction_id == 2
    pre = [e for e in ctl.events if e.kind == EVENT_PREEMPTED]
    assert len(pre) == 1 and pre[0].reaction_id == 1 and "L/RO" in pre[0].reason
    sent = [e.text for e in ctl.backend.command_log.entries("sent")]
    i_stop = sent.index("stop")
    assert "raw S48" in sent[i_stop:]  # eyelids reopened by the preempted reaction
    run(ctl, clock, 12.0, until=lambda: not ctl.executor.busy)
    assert ctl.events[-1].kind == EVENT_DONE and ctl.events[-1].reaction_id == 2
    assert ctl.backend.face_state().eyelids_open
    assert all(ctl.backend.limit_hits(p) == 0 for p in ctl.backend.parts())


def test_retraction_cancels_only_the_running_reaction_of_that_episode():
    ctl, clock = make_controller()
    ctl.on_decision(decision("R", "LO", 5))
    run(ctl, clock, 0.05)  # eyelids closed, arm moving
    assert not ctl.on_retraction(4)  # another episode: nothing happens
    assert ctl.executor.busy
    assert ctl.on_retraction(5, "rest check")
    assert not ctl.executor.busy
    ab = [e for e in ctl.events if e.kind == EVENT_ABORTED]
    assert len(ab) == 1 and "retracted: rest check (episode 5)" in ab[0].reason
    sent = [e.text for e in ctl.backend.command_log.entries("sent")]
    assert "stop" in sent and "raw S48" in sent[sent.index("stop") :]  # parts stopped, eyelids reopened
    assert ctl.backend.face_state().eyelids_open
    assert not ctl.on_retraction(5)  # nothing runs any more
    # a finished reaction is left as it is
    ctl.on_decision(decision("L", "RO", 6))
    run(ctl, clock, 12.0, until=lambda: not ctl.executor.busy)
    assert not ctl.on_retraction(6) and ctl.events[-1].kind == EVENT_DONE


def test_ignore_policy_refuses_decisions_while_busy():
    r = _reactions_with(lambda r: r.update(preemption="ignore"))
    ctl, clock = make_controller(reactions=r)
    ctl.on_decision(decision("R", "LO", 1))
    ev = ctl.on_decision(decision("L", "RO", 2))
    assert ev.kind == EVENT_REFUSED and "busy" in ev.reason and "ignore" in ev.reason
    run(ctl, clock, 12.0, until=lambda: not ctl.executor.busy)
    assert [e.reaction_id for e in ctl.events if e.kind == EVENT_DONE] == [1]


def test_disarmed_controller_moves_nothing():
    ctl, clock = make_controller({"controller": {"start_armed": False}})
    ev = ctl.on_decision(decision("R", "LO"))
    assert ev.kind == EVENT_REFUSED and "disarmed" in ev.reason
    with pytest.raises(NotArmed):
        ctl.command_trajectory("head", ["neck_yaw"], [([5.0], 1.0)])
    assert ctl.backend.command_log.entries("sent") == []
    ctl.arm()
    ctl.on_decision(decision("R", "LO", 2))
    run(ctl, clock, 0.3)
    ctl.disarm("test")
    run(ctl, clock, 0.2)
    assert np.all(all_velocities(ctl) == 0.0)
    assert any(e.kind == EVENT_ABORTED and "disarmed" in e.reason for e in ctl.events)


def test_watchdog_latches_estop_when_the_backend_stops_answering():
    ctl, clock = make_controller()
    ctl.on_decision(decision("D", "RO"))
    run(ctl, clock, 0.3)
    ctl.backend.fault = "reads"  # encoders no longer answer; commands still reach the robot
    t0 = clock.now()
    run(ctl, clock, 2.0, dt=0.005, until=lambda: ctl.estop_state.active)
    assert ctl.estop_state.active and "watchdog" in ctl.estop_state.reason
    assert ctl.params.watchdog_timeout < clock.now() - t0 <= ctl.params.watchdog_timeout + 0.03
    ctl.backend.fault = None
    run(ctl, clock, 0.1)
    assert np.all(all_velocities(ctl) == 0.0)
    assert not ctl.executor.busy and not ctl.armed
    assert ctl.on_decision(decision("R", "LO", 2)).kind == EVENT_REFUSED


def test_unresponsive_backend_trips_watchdog_and_refuses_commands():
    ctl, clock = make_controller()
    ctl.backend.fault = "unresponsive"
    run(ctl, clock, 1.0)
    assert ctl.estop_state.active and "does not answer" in ctl.estop_state.reason
    st = ctl.status()
    assert st["estop"] and not st["armed"]


def test_joint_and_face_state_published_at_the_configured_rate_in_radians():
    ctl, clock = make_controller()
    samples, faces = [], []
    ctl.add_state_listener(samples.append)
    ctl.add_face_listener(faces.append)
    run(ctl, clock, 1.0, dt=0.005)
    assert 49 <= len(samples) <= 51 and len(faces) == len(samples)
    s = samples[-1]
    assert len(s.names) == 22 and s.names[:3] == ["neck_pitch", "neck_roll", "neck_yaw"]
    assert s.names[6] == "r_shoulder_pitch"
    np.testing.assert_allclose(s.positions[6], np.radians(-30.0))
    np.testing.assert_allclose(s.positions[5], np.radians(10.0))


def test_decision_in_a_foreign_frame_or_unknown_class_is_refused():
    ctl, _ = make_controller()
    d = decision("R", "LO")
    d.frame_id = "camera"
    assert "frame 'camera'" in ctl.on_decision(d).reason
    assert "unknown behaviour 'X'" in ctl.on_decision(decision("X", "LO")).reason
    # no valid position: the configured fallback target is used
    ev = ctl.on_decision(decision("R", "LO", position=(float("nan"),) * 3))
    assert ev.kind == EVENT_STARTED and "fallback" in ev.detail
