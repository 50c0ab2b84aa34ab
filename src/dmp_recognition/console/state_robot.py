"""Console state of the robot panel: armed, e-stop, joints, face, reaction events (a part of
:class:`~dmp_recognition.console.state.ConsoleState`)."""

from __future__ import annotations

import math

from dmp_recognition.console.views import (
    EVENT_KINDS,
    JOINT_REDRAW_RAD,
    JointView,
    PanelState,
    _count,
    _moved,
)


class RobotPanel(PanelState):
    """Robot panel: safety, joints, face, reactions (part of :class:`ConsoleState`: its lock, clocks,
    counters and views are set up there)."""

    # ------------------------------------------------------------------ robot
    def on_armed(self, msg) -> None:
        """``~armed`` (std_msgs/Bool, latched)."""
        with self._lock:
            old, self.robot.armed = self.robot.armed, bool(msg.data)
            if old != self.robot.armed:
                self.log("ok" if msg.data else "warn", "robot", "robot ARMED" if msg.data else "robot disarmed")
            self._touch("robot")

    def on_estopped(self, msg) -> None:
        """``~estopped`` (std_msgs/Bool, latched)."""
        with self._lock:
            old, self.robot.estopped = self.robot.estopped, bool(msg.data)
            if old != self.robot.estopped:
                if msg.data:
                    self.log("error", "robot", "E-STOP latched")
                elif old is not None:
                    self.log("ok", "robot", "e-stop cleared")
            self._touch("robot")

    def on_joint_states(self, msg) -> None:
        """``sensor_msgs/JointState`` (radians, rad/s)."""
        now = self.clock()
        with self._lock:
            vel = list(msg.velocity)
            self.robot.joints = [
                JointView(n, float(p), float(vel[k]) if k < len(vel) else math.nan)
                for k, (n, p) in enumerate(zip(msg.name, msg.position))
            ]
            _count(self._joint_rate, now, self._last_joint_mono, self.stale_after)
            self._last_joint_mono = now
            key = [hash(tuple(msg.name))] + [j.position for j in self.robot.joints]
            if _moved(key, self._drawn_joints, JOINT_REDRAW_RAD):
                self._drawn_joints = key
                self._touch("robot")

    def on_face_state(self, msg) -> None:
        """``dmp_recognition/FaceState``."""
        with self._lock:
            eyes = "open" if msg.eyelids_open else "closed"
            self.robot.face = (
                f"eyebrows {msg.left_eyebrow}/{msg.right_eyebrow}, mouth {msg.mouth}, eyelids "
                f"{msg.eyelids} ({eyes}), {msg.blinks} blinks"
            )
            self._touch("robot")

    def on_reaction_event(self, msg) -> None:
        """``dmp_recognition/ReactionEvent`` (``~events``)."""
        with self._lock:
            rb = self.robot
            kind = EVENT_KINDS.get(int(msg.kind), f"kind {msg.kind}")
            label = f"{msg.behaviour}/{msg.object}" if msg.behaviour else "manual"
            head = f"reaction {msg.reaction_id} ({label}, episode {msg.episode})"
            if kind == "STARTED":
                rb.reaction, rb.step = head, ""
                text, level = f"{head} started", "info"
            elif kind == "STEP":
                rb.reaction = head
                rb.step = f"{msg.step_index}: {msg.step} [{msg.step_kind}] {msg.part} {msg.detail}".strip()
                text, level = f"{head} step {rb.step}", "info"
            elif kind == "DONE":
                rb.reaction, rb.step = "", ""
                text, level = f"{head} done", "ok"
            else:
                if kind in ("PREEMPTED", "ABORTED"):
                    rb.reaction, rb.step = "", ""
                text, level = f"{head} {kind.lower()}: {msg.reason}", "warn"
            rb.last_event = text
            self.log(level, "robot", text)
            self._touch("robot")
