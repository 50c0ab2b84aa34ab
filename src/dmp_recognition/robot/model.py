"""iCub model data shared by every backend: parts, joint names, default limits, face and state records.

Units: joint positions in degrees and speeds in degrees/second inside this package (the iCub/YARP convention);
the ROS adapter converts to radians. Cartesian points in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

HEAD = "head"
RIGHT_ARM = "right_arm"
FACE = "face"

#: Head joints in controlboard order (iCub names, 6 DOF).
HEAD_JOINTS = ("neck_pitch", "neck_roll", "neck_yaw", "eyes_tilt", "eyes_version", "eyes_vergence")
#: Right arm joints in controlboard order (7 arm + 9 hand, iCub names).
RIGHT_ARM_JOINTS = (
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
    "r_hand_finger",
    "r_thumb_oppose",
    "r_thumb_proximal",
    "r_thumb_distal",
    "r_index_proximal",
    "r_index_distal",
    "r_middle_proximal",
    "r_middle_distal",
    "r_pinky",
)
#: Joint names per part.
PART_JOINTS = {HEAD: HEAD_JOINTS, RIGHT_ARM: RIGHT_ARM_JOINTS}

#: Simulator position limits (degrees) per part, used when a backend cannot read them and none are configured.
DEFAULT_LIMITS_DEG = {
    HEAD: ((-40.0, 30.0), (-70.0, 60.0), (-55.0, 55.0), (-35.0, 15.0), (-50.0, 52.0), (0.0, 90.0)),
    RIGHT_ARM: (
        (-95.0, 10.0),
        (0.0, 160.8),
        (-37.0, 80.0),
        (15.5, 106.0),
        (-90.0, 90.0),
        (-90.0, 0.0),
        (-20.0, 40.0),
        (0.0, 60.0),
        (10.0, 90.0),
        (0.0, 90.0),
        (0.0, 180.0),
        (0.0, 90.0),
        (0.0, 180.0),
        (0.0, 90.0),
        (0.0, 180.0),
        (0.0, 270.0),
    ),
}

#: Face parts of the emotionInterface and their emotions.
FACE_PARTS = ("leb", "reb", "mou", "eli", "all")
FACE_EMOTIONS = ("neu", "hap", "sad", "sur", "ang", "evi", "shy", "cun")


@dataclass
class PartSpec:
    """Joints and limits of one controlboard part.

    Parameters
    ----------
    name : str
        Part name (``"head"``, ``"right_arm"``).
    joints : tuple of str
        Joint names in controlboard order.
    lower, upper : array, shape (n,)
        Position limits, degrees.
    max_speed : array, shape (n,)
        Largest allowed reference speed, degrees/second.
    """

    name: str
    joints: tuple
    lower: np.ndarray
    upper: np.ndarray
    max_speed: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.joints)
        self.lower = np.asarray(self.lower, dtype=float).reshape(n)
        self.upper = np.asarray(self.upper, dtype=float).reshape(n)
        self.max_speed = np.broadcast_to(np.asarray(self.max_speed, dtype=float), (n,)).copy()
        if np.any(self.lower > self.upper):
            raise ValueError(f"part {self.name}: a lower limit exceeds its upper limit")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def index(self, joint: str) -> int:
        """Controlboard index of ``joint`` (raises KeyError with the known names)."""
        try:
            return self.joints.index(joint)
        except ValueError:
            raise KeyError(f"part {self.name} has no joint {joint!r} (joints: {', '.join(self.joints)})") from None


def default_part_spec(part: str, max_speed: float = 60.0) -> PartSpec:
    """PartSpec of ``part`` with the simulator limits and one speed limit (degrees/second) for every joint."""
    lim = np.asarray(DEFAULT_LIMITS_DEG[part], dtype=float)
    return PartSpec(part, PART_JOINTS[part], lim[:, 0], lim[:, 1], np.full(len(lim), max_speed))


@dataclass
class FaceState:
    """State of the iCub face.

    Attributes
    ----------
    left_eyebrow, right_eyebrow, mouth, eyelids : str
        Emotion code (``neu``, ``sur``, ...) or raw code last set (``L08``, ``S24``, ...).
    eyelids_open : bool
        False while a blink holds the eyelids closed.
    blinks : int
        Number of completed blinks since start.
    eyelids_owner : str
        Component that owns the eyelids (``""`` when none).
    """

    left_eyebrow: str = "neu"
    right_eyebrow: str = "neu"
    mouth: str = "neu"
    eyelids: str = "neu"
    eyelids_open: bool = True
    blinks: int = 0
    eyelids_owner: str = ""

    def copy(self) -> FaceState:
        """Independent copy."""
        return FaceState(**self.__dict__)


@dataclass
class JointStateSample:
    """Joint state of every part at one instant, in ROS units.

    Attributes
    ----------
    stamp : float
        Controller clock time, seconds.
    names : list of str
        iCub joint names (head then right arm).
    positions : list of float
        Radians.
    velocities : list of float
        Radians/second (empty when unknown).
    """

    stamp: float
    names: list
    positions: list
    velocities: list = field(default_factory=list)


@dataclass
class DecisionInput:
    """A recognition decision as the controller receives it (ROS-free copy of dmp_recognition/Decision).

    Attributes
    ----------
    behaviour : str
        ``"R"``, ``"D"`` or ``"L"`` (reach from the right / directly / from the left, actor's point of view).
    object : str
        ``"LO"`` or ``"RO"`` (left / right object with respect to the actor).
    position : tuple of float or None
        Object centre in the mocap world frame, metres (None or NaN: use the configured fallback target).
    frame_id : str
        Frame of ``position`` (``""`` = unknown, taken as the configured world frame).
    episode : int
        Recognizer episode counter.
    stamp : float
        Capture time of the deciding frame, seconds (informational).
    """

    behaviour: str
    object: str
    position: tuple | None = None
    frame_id: str = ""
    episode: int = 0
    stamp: float = 0.0

    def position_valid(self) -> bool:
        """True when ``position`` holds three finite numbers."""
        if self.position is None or len(self.position) != 3:
            return False
        return all(math.isfinite(float(v)) for v in self.position)


# Reaction event kinds (same numbering as msg/ReactionEvent.msg).
EVENT_STARTED = 0
EVENT_STEP = 1
EVENT_DONE = 2
EVENT_REFUSED = 3
EVENT_PREEMPTED = 4
EVENT_ABORTED = 5
EVENT_NAMES = {0: "started", 1: "step", 2: "done", 3: "refused", 4: "preempted", 5: "aborted"}


@dataclass
class ReactionEvent:
    """One reaction event (started, each step, done, refused with reason, preempted, aborted).

    Attributes
    ----------
    kind : int
        One of the ``EVENT_*`` constants.
    stamp : float
        Controller clock time, seconds.
    reaction_id : int
        Counter of reactions since start (0 for refusals of manual commands).
    behaviour, object : str
        Decision class the reaction answers (empty for manual commands).
    episode : int
        Recognizer episode of the decision.
    step, step_kind : str
        Name and kind (``expression``, ``blink``, ``gaze``, ``posture``, ``hold``, ``manual``) of the step.
    step_index : int
        Index of the step in the reaction sequence (-1 when not about a step).
    part : str
        Part the step commands (``head``, ``right_arm``, ``face``, ``gaze``; empty otherwise).
    joint_names : list of str
        Joints commanded by the step.
    targets_deg : list of float
        Joint targets of the step, degrees (the ROS message carries radians).
    target_point : tuple or None
        Gaze target in the robot root frame, metres.
    detail : str
        Face command or other detail of the step (e.g. ``"leb sur, reb sur"``).
    reason : str
        Why the reaction was refused, preempted or aborted.
    """

    kind: int
    stamp: float
    reaction_id: int = 0
    behaviour: str = ""
    object: str = ""
    episode: int = 0
    step: str = ""
    step_kind: str = ""
    step_index: int = -1
    part: str = ""
    joint_names: list = field(default_factory=list)
    targets_deg: list = field(default_factory=list)
    target_point: tuple | None = None
    detail: str = ""
    reason: str = ""

    @property
    def kind_name(self) -> str:
        """Lower-case name of :attr:`kind`."""
        return EVENT_NAMES.get(self.kind, str(self.kind))
