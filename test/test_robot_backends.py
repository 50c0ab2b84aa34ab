"""Mock kinematics, the world->root transform, configuration errors and the ROS-trajectory backend."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_robot_helpers import decision, make_controller, run

from dmp_recognition import schema
from dmp_recognition.robot.clock import SimClock
from dmp_recognition.robot.config import build_controller, load_config, part_specs, robot_config
from dmp_recognition.robot.errors import BackendError, BackendUnavailable, RobotConfigError
from dmp_recognition.robot.mock import MockICub
from dmp_recognition.robot.model import EVENT_DONE, EVENT_STARTED
from dmp_recognition.robot.reactions import ReactionLibrary
from dmp_recognition.robot.transform import RootTransform, head_angles_for_point


def _mock():
    clock = SimClock()
    return MockICub(part_specs(load_config()), clock, stop_deceleration=1000.0), clock


def test_mock_moves_at_the_reference_speed_and_decelerates_on_stop():
    m, clock = _mock()
    tgt, spd = np.zeros(6), np.full(6, 10.0)
    tgt[2] = 30.0
    m.move("head", tgt, spd)
    clock.advance(1.5)
    assert m.positions("head")[2] == pytest.approx(15.0)
    assert m.velocities("head")[2] == pytest.approx(10.0) and not m.motion_done("head")
    clock.advance(2.0)
    assert m.positions("head")[2] == pytest.approx(30.0) and m.motion_done("head")
    tgt[2] = -30.0
    spd[2] = 50.0
    m.move("head", tgt, spd)
    clock.advance(0.2)
    m.stop("head")  # 50 deg/s at 1000 deg/s^2: 50 ms and 1.25 deg to rest
    p0 = m.positions("head")[2]
    clock.advance(0.03)
    assert 0 < abs(m.velocities("head")[2]) < 50.0
    clock.advance(0.03)
    assert m.velocities("head")[2] == 0.0 and m.positions("head")[2] == pytest.approx(p0 - 1.25)


def test_mock_mechanical_limits_face_codes_and_faults():
    m, clock = _mock()
    tgt = np.zeros(6)
    tgt[0] = 80.0  # beyond the 30 deg limit: the mock stops at it and counts the hit
    m.move("head", tgt, np.full(6, 100.0))
    clock.advance(2.0)
    assert m.positions("head")[0] == 30.0 and m.limit_hits("head") == 1
    m.set_face_raw("S24")
    assert not m.face_state().eyelids_open
    m.set_face_raw("S48")
    assert m.face_state().blinks == 1
    with pytest.raises(BackendError, match="invalid raw code"):
        m.set_face_raw("X99")
    with pytest.raises(BackendError, match="unknown part/emotion"):
        m.set_face("leb", "angry")
    m.fault = "reads"
    with pytest.raises(BackendUnavailable):
        m.positions("head")
    m.stop("head")  # commands still accepted


def test_root_transform_maps_world_points_and_round_trips():
    t = RootTransform.from_config(schema.to_dict(robot_config(load_config()).root_in_world))
    np.testing.assert_allclose(t.world_to_root((0.45, 0.17, 1.15)), (-0.50, 0.17, 0.30), atol=1e-12)
    r = RootTransform((1.0, 2.0, 0.5), (0.0, 0.0, 90.0))
    np.testing.assert_allclose(r.world_to_root((1.0, 3.0, 0.5)), (1.0, 0.0, 0.0), atol=1e-12)
    p = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(r.root_to_world(r.world_to_root(p)), p)
    yaw, pitch = head_angles_for_point((-1.0, -1.0, 0.0))  # ahead and to the robot's left
    assert yaw == pytest.approx(45.0) and pitch == pytest.approx(0.0)
    with pytest.raises(RobotConfigError):
        RootTransform.from_config({"position": [0, 0, float("nan")]})


@pytest.mark.parametrize(
    "change,match",
    [
        (lambda r: r.update(preemption="sometimes"), "preemption"),
        (lambda r: r["counter_action"]["gestures"]["LO"].update(near=["no_such_posture"]), "unknown posture"),
        (lambda r: r["postures"]["arm_home"]["joints"].update(r_knee=3.0), "no joint 'r_knee'"),
        (lambda r: r["postures"]["arm_home"].update(duration=0), r"postures.arm_home.duration: .*greater than 0"),
        (lambda r: r.setdefault("expressions", {}).update(bad={"leb": "grin"}), r"expressions.bad.leb: .*'neu'"),
        (lambda r: r["sequence"].append({"do": "dance"}), r"sequence.8.do: .*'expression'"),
        (lambda r: r["counter_action"]["side"].update(R="above"), "no gesture for it"),
    ],
)
def test_reaction_config_errors_are_clear(change, match):
    cfg = load_config()
    r = copy.deepcopy(cfg["_reactions"])
    change(r)
    with pytest.raises(RobotConfigError, match=match):
        ReactionLibrary(r, part_specs(cfg), RootTransform())


def test_robot_config_errors_are_clear():
    with pytest.raises(RobotConfigError, match="backend"):
        build_controller(load_config(overrides={"backend": "telepathy"}), SimClock())
    with pytest.raises(RobotConfigError, match="has no joint 'neck_twist'"):
        build_controller(load_config(overrides={"safety": {"envelope": {"head": {"neck_twist": [0, 1]}}}}), SimClock())
    with pytest.raises(RobotConfigError, match="do not overlap"):
        build_controller(load_config(overrides={"safety": {"envelope": {"head": {"neck_yaw": [60, 70]}}}}), SimClock())
    with pytest.raises(RobotConfigError, match="unknown key"):
        build_controller(load_config(overrides={"controller": {"tick_hz": 3}}), SimClock())
    with pytest.raises(RobotConfigError, match="no such file"):
        load_config("/nonexistent/icub.yaml")


class _IO:
    def __init__(self):
        self.trajectories, self.faces = [], []

    def publish_trajectory(self, cmd):
        self.trajectories.append(cmd)

    def publish_face(self, f):
        self.faces.append(f)


def test_ros_backend_publishes_one_trajectory_per_part_in_radians():
    io = _IO()
    clock = SimClock()
    cfg = load_config(overrides={"backend": "ros", "blinker": {"enabled": False}})
    ctl = build_controller(cfg, clock, ros_io=io)
    assert not ctl.armed  # a real backend starts disarmed
    ctl.arm()
    assert ctl.on_decision(decision("L", "LO")).kind == EVENT_STARTED
    parts = [c.part for c in io.trajectories]
    assert parts[:2] == ["head", "right_arm"]
    head = io.trajectories[0]
    assert head.joint_names[2] == "neck_yaw" and head.positions[2] < np.radians(-10)
    arm = io.trajectories[1]
    target = ctl.reactions.postures["arm_LO_robot_left"].joints
    np.testing.assert_allclose(np.degrees(arm.positions[:4]), [target[j] for j in arm.joint_names[:4]], atol=1e-9)
    assert 0.9 < arm.duration <= 1.2 + 1e-6  # constant-time keyframe, never faster than configured
    assert io.faces and io.faces[0].left_eyebrow == "sur"
    run(ctl, clock, 12.0, until=lambda: not ctl.executor.busy)
    assert ctl.events[-1].kind == EVENT_DONE
    n = len(io.trajectories)
    ctl.estop("test")
    assert {c.part for c in io.trajectories[n:]} == {"head", "right_arm"}  # hold-position trajectories
    assert all(c.duration == pytest.approx(0.1) for c in io.trajectories[n:])


def test_ros_backend_stale_feedback_trips_the_watchdog():
    io = _IO()
    clock = SimClock()
    cfg = load_config(
        overrides={"backend": "ros", "blinker": {"enabled": False}, "ros": {"feedback_topic": "/icub/joint_states"}}
    )
    ctl = build_controller(cfg, clock, ros_io=io)
    names = [j for p in ctl.backend.parts() for j in ctl.backend.spec(p).joints]
    ctl.backend.update_feedback(names, [0.1] * len(names))
    ctl.arm()
    run(ctl, clock, 0.3)
    assert not ctl.estop_state.active
    run(ctl, clock, 1.5)  # no more feedback
    assert ctl.estop_state.active and "feedback" in ctl.estop_state.reason


def test_controller_close_stops_every_part():
    ctl, clock = make_controller()
    ctl.on_decision(decision("R", "LO"))
    run(ctl, clock, 0.3)
    ctl.close()
    assert [e.text for e in ctl.backend.command_log.entries("sent")][-2:] == ["stop", "stop"]
