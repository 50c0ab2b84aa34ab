"""rospy adapter of the iCub controller (thin): parameters -> :func:`dmp_recognition.robot.config.build_controller`,
ROS messages <-> the controller's plain-Python calls. All behaviour lives in :mod:`dmp_recognition.robot`.

Inputs: the decision topic (dmp_recognition/Decision), ``~<part>/command`` (trajectory_msgs/JointTrajectory,
radians), ``~cmd/arm`` (std_msgs/Bool), ``~cmd/estop`` (std_msgs/Bool, true latches), ``~cmd/reset``
(std_msgs/Empty); services ``~arm`` (std_srvs/SetBool), ``~estop`` and ``~reset`` (std_srvs/Trigger).
Outputs: joint states (sensor_msgs/JointState, radians, iCub names), ``~face_state`` (dmp_recognition/FaceState,
header frame ``face_frame``), ``~events`` (dmp_recognition/ReactionEvent, header frame ``root_frame``: the frame of
``target_point``), ``~armed`` / ``~estopped`` (std_msgs/Bool, latched), ``/diagnostics`` through
diagnostic_updater (tasks ``safety``, ``controller loop`` and ``joint_states topic status`` with their frequency
checks); with the ros backend also one JointTrajectory topic per part and ``~face_command``.
"""

from __future__ import annotations

import math
import sys
import threading

import diagnostic_updater
import rospy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Empty
from std_srvs.srv import SetBool, SetBoolResponse, Trigger, TriggerResponse
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from dmp_recognition import schema
from dmp_recognition.msg import Decision, FaceState, ReactionEvent, RecognitionSignals
from dmp_recognition.robot.config import build_controller, load_config, load_yaml, merge, robot_config
from dmp_recognition.robot.errors import CommandRefused, RobotError
from dmp_recognition.robot.model import DecisionInput
from dmp_recognition.robot.ros_backend import RosTrajectoryBackend

_NODE_KEYS = ("config_file", "reactions_file", "overlay_file")


def _drop_empty(d: dict) -> dict:
    """Parameters with empty-string values (unset launch arguments) removed, recursively."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            v = _drop_empty(v)
            if v:
                out[k] = v
        elif v != "":
            out[k] = v
    return out


class _RosIO:
    """Publishers the ros backend uses (JointTrajectory per part, face commands)."""

    def __init__(self, topics: dict, face_topic: str):
        self.pubs = {p: rospy.Publisher(t, JointTrajectory, queue_size=10) for p, t in topics.items()}
        self.face_pub = rospy.Publisher(face_topic, FaceState, queue_size=10) if face_topic else None

    def publish_trajectory(self, cmd) -> None:
        msg = JointTrajectory()
        msg.header.stamp = rospy.Time.now()
        msg.joint_names = list(cmd.joint_names)
        pt = JointTrajectoryPoint(positions=list(cmd.positions))
        pt.time_from_start = rospy.Duration.from_sec(cmd.duration)
        msg.points = [pt]
        self.pubs[cmd.part].publish(msg)

    def publish_face(self, face) -> None:
        if self.face_pub is not None:
            self.face_pub.publish(face_msg(face))


def face_msg(f, frame_id: str = "head") -> FaceState:
    """dmp_recognition/FaceState from a robot.model.FaceState (header: now, ``frame_id``)."""
    m = FaceState(
        left_eyebrow=f.left_eyebrow,
        right_eyebrow=f.right_eyebrow,
        mouth=f.mouth,
        eyelids=f.eyelids,
        eyelids_open=f.eyelids_open,
        blinks=f.blinks,
        eyelids_owner=f.eyelids_owner,
    )
    m.header.stamp = rospy.Time.now()
    m.header.frame_id = frame_id
    return m


def event_msg(e, frame_id: str = "root_link") -> ReactionEvent:
    """dmp_recognition/ReactionEvent (radians) from a robot.model.ReactionEvent (degrees); the header's
    ``frame_id`` is the robot root frame ``target_point`` is expressed in."""
    m = ReactionEvent(
        kind=e.kind,
        reaction_id=e.reaction_id,
        episode=e.episode,
        behaviour=e.behaviour,
        object=e.object,
        step=e.step,
        step_kind=e.step_kind,
        step_index=e.step_index,
        part=e.part,
        joint_names=list(e.joint_names),
        targets=[math.radians(v) for v in e.targets_deg],
        detail=e.detail,
        reason=e.reason,
    )
    m.header.stamp = rospy.Time.now()
    m.header.frame_id = frame_id
    if e.target_point is not None:
        m.has_target_point = True
        m.target_point = Point(*e.target_point)
    return m


def node_config(params: dict) -> dict:
    """The node's configuration from its private parameters (``config_file``, ``overlay_file``,
    ``reactions_file`` and overrides of any key); validated, RobotConfigError (a schema ConfigError) naming the
    key otherwise."""
    params = params or {}
    overrides = _drop_empty({k: v for k, v in params.items() if k not in _NODE_KEYS})
    if params.get("overlay_file"):
        overrides = merge(load_yaml(params["overlay_file"]), overrides)
    cfg = load_config(params.get("config_file") or None, params.get("reactions_file") or None, overrides)
    from dmp_recognition.robot.config import reactions_config

    reactions_config(cfg["_reactions"])
    return cfg


def fill_safety(stat, st: dict):
    """Fill a diagnostic_updater.DiagnosticStatusWrapper from :meth:`RobotController.status`: ERROR while the
    e-stop is latched or the last e-stop was not delivered, WARN while disarmed or with arming warnings, else OK."""
    if not st["estop_delivered"]:
        level = DiagnosticStatus.ERROR
        msg = "E-STOP NOT DELIVERED to " + ", ".join(st["estop_undelivered"]) + f": E-STOP: {st['estop_reason']}"
    elif st["estop"]:
        level, msg = DiagnosticStatus.ERROR, f"E-STOP: {st['estop_reason']}"
    elif not st["armed"] or st.get("arm_warnings"):
        level, msg = DiagnosticStatus.WARN, st["arm_message"]
    else:
        level, msg = DiagnosticStatus.OK, st["arm_message"]
    stat.summary(level, msg)
    for k, v in st.items():
        stat.add(k, str(v))
    return stat


class IcubControllerNode:
    """Wires ROS topics and services to a :class:`~dmp_recognition.robot.controller.RobotController`."""

    def __init__(self):
        cfg = node_config(rospy.get_param("~", {}) or {})
        self.cfg = cfg
        rc = self.rc = robot_config(cfg)
        ros_io = None
        if rc.backend == "ros":
            ros_io = _RosIO(schema.to_dict(rc.ros.topics), rc.ros.face_topic)
        self.ctl = build_controller(cfg, ros_io=ros_io, start=False)
        self.ctl.add_event_listener(self._on_event)
        self.ctl.add_state_listener(self._on_state)
        self.ctl.add_face_listener(self._on_face)
        self.pub_js = rospy.Publisher(rc.joint_states_topic, JointState, queue_size=10)
        self.pub_face = rospy.Publisher("~face_state", FaceState, queue_size=10)
        self.pub_events = rospy.Publisher("~events", ReactionEvent, queue_size=100)
        self.root_frame, self.face_frame = rc.root_frame, rc.face_frame
        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID(f"{self.ctl.backend.kind} backend")
        self.updater.period = 1.0 / rc.diagnostics_rate
        self.updater.add("safety", lambda stat: fill_safety(stat, self.ctl.status()))
        sr, tr = self.ctl.params.state_rate, self.ctl.params.tick_rate
        self._js_bounds = {"min": sr, "max": sr}  # kept alive: the frequency checks read them
        self._loop_bounds = {"min": tr, "max": tr}
        self.js_freq = diagnostic_updater.HeaderlessTopicDiagnostic(
            "joint_states", self.updater, diagnostic_updater.FrequencyStatusParam(self._js_bounds, 0.1, 10)
        )
        self.loop_freq = diagnostic_updater.FrequencyStatus(
            diagnostic_updater.FrequencyStatusParam(self._loop_bounds, 0.1, 10), "controller loop"
        )
        self.updater.add(self.loop_freq)
        self.pub_armed = rospy.Publisher("~armed", Bool, queue_size=1, latch=True)
        self.pub_estop = rospy.Publisher("~estopped", Bool, queue_size=1, latch=True)
        self.ctl.start()
        if rc.backend == "ros" and rc.ros.feedback_topic:
            rospy.Subscriber(rc.ros.feedback_topic, JointState, self._on_feedback, queue_size=10)
        self._last_flags = None
        self._publish_flags()
        rospy.Subscriber(rc.decision_topic, Decision, self._on_decision, queue_size=10)
        self._retracted = set()
        rospy.Subscriber(rc.signals_topic, RecognitionSignals, self._on_signals, queue_size=100)
        for part in self.ctl.backend.parts():
            rospy.Subscriber(
                f"~{part}/command", JointTrajectory, self._on_trajectory, callback_args=part, queue_size=10
            )
        rospy.Subscriber("~cmd/arm", Bool, lambda m: self._arm(m.data))
        rospy.Subscriber("~cmd/estop", Bool, lambda m: self._estop("e-stop topic") if m.data else None)
        rospy.Subscriber("~cmd/reset", Empty, lambda m: self._reset())
        rospy.Service("~arm", SetBool, lambda req: SetBoolResponse(*self._arm(req.data)))
        rospy.Service("~estop", Trigger, lambda req: TriggerResponse(*self._estop("e-stop service")))
        rospy.Service("~reset", Trigger, lambda req: TriggerResponse(*self._reset()))
        self._thread = threading.Thread(target=self._loop, name="icub_controller loop", daemon=True)
        rospy.on_shutdown(self.ctl.close)
        rospy.loginfo(
            "icub_controller: %s backend, %s, decisions on %s",
            self.ctl.backend.kind,
            "armed" if self.ctl.armed else "disarmed",
            rc.decision_topic,
        )

    # ------------------------------------------------------------------ callbacks
    def _on_feedback(self, m: JointState) -> None:
        """Measured joint positions (radians) for the ROS backend, which has no readback of its own."""
        backend = self.ctl.backend
        if isinstance(backend, RosTrajectoryBackend):
            backend.update_feedback(m.name, m.position)

    def _on_decision(self, m: Decision) -> None:
        p = m.object_position
        self.ctl.on_decision(
            DecisionInput(m.behaviour, m.object, (p.x, p.y, p.z), m.header.frame_id, m.episode, m.header.stamp.to_sec())
        )

    def _on_signals(self, m: RecognitionSignals) -> None:
        """Feeds the input watchdog; REJECTED after a decision ("no known action"): cancel that episode's reaction
        if it still runs."""
        self.ctl.feed_input()
        if m.state != RecognitionSignals.REJECTED or m.episode in self._retracted:
            return
        self._retracted.add(m.episode)
        if self.ctl.on_retraction(m.episode):
            rospy.logwarn(
                "icub_controller: episode %d rejected by the recognizer (no known action): reaction cancelled",
                m.episode,
            )

    def _on_trajectory(self, m: JointTrajectory, part: str) -> None:
        pts = [([math.degrees(v) for v in pt.positions], pt.time_from_start.to_sec()) for pt in m.points]
        try:
            self.ctl.command_trajectory(part, list(m.joint_names), pts)
        except CommandRefused as e:
            rospy.logwarn("icub_controller: %s trajectory refused: %s", part, e.reason)
        except RobotError as e:
            rospy.logerr("icub_controller: %s trajectory failed: %s", part, e)

    def _arm(self, on: bool) -> tuple:
        try:
            msg = self.ctl.arm() if on else self.ctl.disarm("disarm requested over ROS")
            ok = True
        except RobotError as e:
            ok, msg = False, str(getattr(e, "reason", e))
            rospy.logwarn("icub_controller: %s", msg)
        self._publish_flags()
        return ok, msg

    def _estop(self, source: str) -> tuple:
        """Latch the e-stop; success is False when the stop could not be delivered to every part."""
        msg = self.ctl.estop(source)
        self._publish_flags()
        if not self.ctl.estop_state.delivered:
            rospy.logerr("icub_controller: %s", msg)
        return self.ctl.estop_state.delivered, msg

    def _reset(self) -> tuple:
        msg = self.ctl.reset()
        self._publish_flags()
        return True, msg

    def _on_event(self, e) -> None:
        self.pub_events.publish(event_msg(e, self.root_frame))

    def _on_state(self, s) -> None:
        m = JointState(name=list(s.names), position=list(s.positions), velocity=list(s.velocities))
        m.header.stamp = rospy.Time.now()
        self.pub_js.publish(m)
        self.js_freq.tick()

    def _on_face(self, f) -> None:
        self.pub_face.publish(face_msg(f, self.face_frame))

    def _publish_flags(self) -> None:
        flags = (self.ctl.armed, self.ctl.estop_state.active)
        if flags != self._last_flags:
            self._last_flags = flags
            self.pub_armed.publish(Bool(flags[0]))
            self.pub_estop.publish(Bool(flags[1]))

    # ------------------------------------------------------------------ loop
    def _loop(self) -> None:
        rate = rospy.Rate(self.ctl.params.tick_rate)
        while not rospy.is_shutdown():
            try:
                self.ctl.tick()
            except RobotError as e:
                rospy.logerr_throttle(1.0, f"icub_controller: {e}")
            self.loop_freq.tick()
            self._publish_flags()
            self.updater.update()
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                return

    def spin(self) -> None:
        """Run the controller loop until shutdown."""
        self._thread.start()
        rospy.spin()


def main(argv=None) -> int:
    """Entry point of scripts/icub_controller_node."""
    rospy.init_node("icub_controller", argv=argv)
    try:
        with schema.exit_on_config_error("icub_controller"):  # one line naming the key, exit status 2
            node = IcubControllerNode()
    except RobotError as e:
        rospy.logfatal(f"icub_controller: cannot start: {e}")
        return 1
    node.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
