"""The controller node's ROS side without a master: diagnostics content (diagnostic_updater) and message headers."""

from __future__ import annotations

import pytest

rospy = pytest.importorskip("rospy")
diagnostic_updater = pytest.importorskip("diagnostic_updater")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from test_robot_helpers import decision, make_controller  # noqa: E402

from dmp_recognition.robot.model import EVENT_STARTED  # noqa: E402
from dmp_recognition.ros.icub_controller import event_msg, face_msg, fill_safety  # noqa: E402


@pytest.fixture(autouse=True)
def ros_time():
    rospy.rostime.set_rostime_initialized(True)  # wall-clock rospy.Time.now() without a master
    yield


def _safety(ctl):
    return fill_safety(diagnostic_updater.DiagnosticStatusWrapper(), ctl.status())


def test_safety_diagnostics_follow_arming_and_a_failed_estop():
    ctl, _ = make_controller()
    try:
        d = _safety(ctl)
        assert d.level == DiagnosticStatus.OK and d.message == "armed"
        values = {kv.key: kv.value for kv in d.values}
        assert values["estop_delivered"] == "True" and values["backend"] == "mock"
        ctl.disarm("test")
        assert _safety(ctl).level == DiagnosticStatus.WARN
        ctl.estop("button")
        d = _safety(ctl)
        assert d.level == DiagnosticStatus.ERROR and d.message == "E-STOP: button"

        def refuse(part):
            raise RuntimeError("unreachable")

        ctl.reset()
        ctl.backend.stop = refuse
        ctl.estop("again")
        d = _safety(ctl)
        assert d.level == DiagnosticStatus.ERROR and d.message.startswith("E-STOP NOT DELIVERED to head, right_arm")
    finally:
        ctl.backend.stop = lambda part: None
        ctl.close()


def test_event_and_face_messages_carry_a_stamped_header_with_their_frame():
    ctl, _ = make_controller()
    try:
        ev = ctl.on_decision(decision("R", "LO"))
        assert ev.kind == EVENT_STARTED
        m = event_msg(ev, "root_link")
        assert m.header.frame_id == "root_link" and m.header.stamp.to_sec() > 0 and m.has_target_point
        f = face_msg(ctl.backend.face_state(), "head")
        assert f.header.frame_id == "head" and f.header.stamp.to_sec() > 0
    finally:
        ctl.close()
