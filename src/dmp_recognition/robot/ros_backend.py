"""ROS-trajectory backend: every move becomes a trajectory_msgs/JointTrajectory per part, for set-ups that bridge
ROS to their robot. No rospy here: the node passes an ``io`` object whose ``publish_trajectory(cmd)`` publishes a
:class:`TrajectoryCommand` (radians, seconds) and whose ``publish_face(face)`` publishes face commands.

State: with a feedback topic (sensor_msgs/JointState of the robot) the encoders are the latest feedback and
feedback older than ``feedback_timeout`` counts as "backend not answering" (the watchdog trips); without one, an
open-loop model (the mock's kinematics at the commanded speeds) estimates the state.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from dmp_recognition.robot.backend import CommandLog, RobotBackend
from dmp_recognition.robot.errors import BackendUnavailable
from dmp_recognition.robot.mock import MockICub
from dmp_recognition.robot.model import FaceState


@dataclass
class TrajectoryCommand:
    """One single-point JointTrajectory for one part.

    Attributes
    ----------
    part : str
    joint_names : list of str
    positions : list of float
        Radians.
    duration : float
        time_from_start of the point, seconds.
    """

    part: str
    joint_names: list
    positions: list
    duration: float


class RosTrajectoryBackend(RobotBackend):
    """Backend publishing JointTrajectory commands (through the node's ``io``).

    Parameters
    ----------
    specs : dict of str to PartSpec
    clock : Clock
    io : object
        ``publish_trajectory(TrajectoryCommand)`` and optionally ``publish_face(FaceState)``.
    feedback : bool, optional (default: False)
        Positions come from :meth:`update_feedback` (else from the open-loop model).
    feedback_timeout : float, optional (default: 0.5)
        Seconds after which feedback is stale.
    stop_duration : float, optional (default: 0.1)
        time_from_start of the hold-position trajectory a stop publishes, seconds.
    home : dict, optional
        Start posture of the open-loop model, degrees.
    command_log : CommandLog, optional
    """

    kind = "ros"
    is_real = True

    def __init__(
        self,
        specs: dict,
        clock,
        io,
        feedback: bool = False,
        feedback_timeout: float = 0.5,
        stop_duration: float = 0.1,
        home: dict | None = None,
        command_log: CommandLog | None = None,
    ):
        super().__init__(specs, command_log)
        self.clock, self.io = clock, io
        self.model = MockICub(specs, clock, home)
        self.feedback, self.feedback_timeout, self.stop_duration = feedback, float(feedback_timeout), stop_duration
        self._fb: dict = {}
        self._fb_t: float | None = None
        self._lock = threading.Lock()
        self._face = FaceState()

    @classmethod
    def from_config(cls, specs, r, clock, io, command_log, home) -> RosTrajectoryBackend:
        """Build from the validated ``ros:`` section of config/icub.yaml (config_schema.RosSection)."""
        return cls(specs, clock, io, bool(r.feedback_topic), r.feedback_timeout, r.stop_duration, home, command_log)

    def update_feedback(self, names, positions_rad) -> None:
        """Joint state of the robot (iCub names, radians); unknown names are ignored."""
        with self._lock:
            for n, p in zip(names, positions_rad):
                self._fb[n] = float(np.degrees(p))
            self._fb_t = self.clock.now()

    def positions(self, part: str) -> np.ndarray:
        """Latest feedback (degrees) or the open-loop estimate."""
        if not self.feedback:
            return self.model.positions(part)
        with self._lock:
            if self._fb_t is None or self.clock.now() - self._fb_t > self.feedback_timeout:
                raise BackendUnavailable(f"no joint-state feedback for {self.feedback_timeout} s")
            spec = self.spec(part)
            missing = [j for j in spec.joints if j not in self._fb]
            if missing:
                raise BackendUnavailable(f"feedback lacks joints {missing[:3]}...")
            return np.array([self._fb[j] for j in spec.joints])

    def motion_done(self, part: str) -> bool:
        """Time-based: the commanded trajectory has had its time (open-loop model)."""
        return self.model.motion_done(part)

    def _publish(self, part: str, targets: np.ndarray, duration: float) -> None:
        spec = self.spec(part)
        cmd = TrajectoryCommand(part, list(spec.joints), np.radians(targets).tolist(), float(duration))
        self.command_log.add("sent", part, f"trajectory {duration:.3f} s " + " ".join(f"{v:.2f}" for v in targets))
        self.io.publish_trajectory(cmd)

    def move(self, part: str, targets, speeds) -> None:
        """Publish one point reached at the pace of the reference speeds (deg, deg/s)."""
        t = np.asarray(targets, dtype=float)
        v = np.abs(np.asarray(speeds, dtype=float))
        cur = self.positions(part)
        moving = np.abs(t - cur) > 1e-9
        dur = float(np.max(np.abs(t - cur)[moving] / v[moving])) if np.any(moving & (v > 0)) else 0.0
        self._publish(part, t, max(dur, 1e-3))
        self.model.move(part, t, v)

    def stop(self, part: str) -> None:
        """Publish a hold-position trajectory at the current positions."""
        self.model.stop(part)
        self._publish(part, self.positions(part), self.stop_duration)

    def set_face(self, part: str, emotion: str) -> None:
        """Track and publish a face command."""
        self.model.set_face(part, emotion)
        self._face_out()

    def set_face_raw(self, code: str) -> None:
        """Track and publish a raw face command."""
        self.model.set_face_raw(code)
        self._face_out()

    def _face_out(self) -> None:
        f = self.model.face_state()
        self.command_log.add("sent", "face", f"face {f.left_eyebrow} {f.right_eyebrow} {f.mouth} {f.eyelids}")
        pub = getattr(self.io, "publish_face", None)
        if pub is not None:
            pub(f)

    def face_state(self) -> FaceState:
        """Face as last commanded."""
        return self.model.face_state()
