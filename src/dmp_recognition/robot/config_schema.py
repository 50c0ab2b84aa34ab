"""The configuration schema of the robot side: every key of config/icub.yaml (with config/icub_yarp.yaml over it)
and config/reactions.yaml, with its type, range and default, in one dataclass tree (:mod:`dmp_recognition.schema`).

Defaults live here once; the YAML files carry overrides and comments. Unknown keys (``safety.margn_deg``), wrong
types (``start_armed: 'no'``), NaN/inf and values out of range are one-line :class:`~dmp_recognition.schema.
ConfigError` messages naming the key. Units: degrees and degrees/second toward the robot, seconds, Hz, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

from pydantic import AfterValidator, Field
from pydantic_core import PydanticCustomError

from dmp_recognition import schema
from dmp_recognition.robot.yarp_backend import YarpSection

Seconds = Annotated[float, Field(gt=0, le=3600)]
Hz = Annotated[float, Field(gt=0, le=1000)]
Degrees = Annotated[float, Field(ge=-360, le=360)]
DegPerS = Annotated[float, Field(gt=0, le=1000)]
Metres = Annotated[float, Field(ge=-100, le=100)]
Point = tuple[Metres, Metres, Metres]
Range = tuple[Degrees, Degrees]


def _sign(value: float) -> float:
    """``value`` when it is 1.0 or -1.0 (an axis direction), else a validation error."""
    if value not in (1.0, -1.0):
        raise PydanticCustomError("sign", "Input should be 1.0 or -1.0")
    return float(value)


Sign = Annotated[float, AfterValidator(_sign)]


def _check(cond: bool, key: str, reason: str) -> None:
    if not cond:
        raise schema.ConfigError(key, reason)


# ---------------------------------------------------------------------------------------------- icub.yaml
@schema.section
@dataclass
class RootInWorldSection:
    """Pose of the robot root frame (x backwards, y right, z up) in the mocap world frame: p_root = R^T (p - pos)."""

    position: Point = (0.95, 0.0, 0.85)
    rpy_deg: tuple[Degrees, Degrees, Degrees] = (0.0, 0.0, 0.0)


@schema.section
@dataclass
class ControllerSection:
    """``controller:`` loop rates (Hz), watchdogs (s), arming and manual trajectories."""

    tick_rate: Hz = 100.0
    state_rate: Hz = 50.0
    watchdog_timeout: Annotated[float, Field(gt=0, le=60)] = 0.5
    start_armed: bool = True
    manual_min_speed: DegPerS = 1.0
    manual_timeout_margin: Annotated[float, Field(ge=0, le=600)] = 2.0
    input_timeout: Annotated[float, Field(ge=0, le=3600)] = 0.0


@schema.section
@dataclass
class BlinkerSection:
    """``blinker:`` the built-in blinker (paused around the scripted blink); seconds between blinks."""

    enabled: bool = True
    min_interval: Annotated[float, Field(gt=0, le=600)] = 3.0
    max_interval: Annotated[float, Field(gt=0, le=600)] = 8.0
    seed: int | None = 0


@schema.section
@dataclass
class PartSection:
    """One controlboard part: speed limit (deg/s; ``max_speed`` for every joint, ``joint_max_speed`` per joint
    over it) and configured limits (deg; replaced by the robot's ``get llim`` on real backends)."""

    max_speed: DegPerS = 30.0
    joint_max_speed: dict[str, DegPerS] = field(default_factory=dict)
    limits: dict[str, Range] = field(default_factory=dict)


@schema.section
@dataclass
class PartsSection:
    """``parts:`` the parts the controller drives (``null`` drops one)."""

    head: PartSection | None = field(default_factory=lambda: PartSection(max_speed=100.0))
    right_arm: PartSection | None = field(default_factory=lambda: PartSection(max_speed=50.0))


@schema.section
@dataclass
class HomeSection:
    """``home:`` start posture of the mock per part (deg; unlisted joints 0 clipped into the limits)."""

    head: dict[str, Degrees] = field(default_factory=lambda: {"eyes_vergence": 10.0})
    right_arm: dict[str, Degrees] = field(
        default_factory=lambda: {
            "r_shoulder_pitch": -30.0,
            "r_shoulder_roll": 30.0,
            "r_shoulder_yaw": 0.0,
            "r_elbow": 45.0,
            "r_wrist_pitch": -5.0,
            "r_hand_finger": 15.0,
            "r_thumb_oppose": 20.0,
            "r_thumb_proximal": 10.0,
            "r_thumb_distal": 10.0,
            "r_index_proximal": 10.0,
            "r_index_distal": 10.0,
            "r_middle_proximal": 10.0,
            "r_middle_distal": 10.0,
            "r_pinky": 10.0,
        }
    )


@schema.section
@dataclass
class EnvelopeSection:
    """``safety.envelope:`` allowed joint ranges per part (deg), intersected with the robot limits."""

    head: dict[str, Range] = field(
        default_factory=lambda: {"neck_pitch": (-30.0, 20.0), "neck_roll": (-10.0, 10.0), "neck_yaw": (-45.0, 45.0)}
    )
    right_arm: dict[str, Range] = field(
        default_factory=lambda: {
            "r_shoulder_pitch": (-80.0, 0.0),
            "r_shoulder_roll": (10.0, 100.0),
            "r_shoulder_yaw": (-20.0, 75.0),
            "r_elbow": (20.0, 100.0),
        }
    )


@schema.section
@dataclass
class SafetySection:
    """``safety:`` distance kept from the robot limits (deg) and the envelope."""

    margin_deg: Annotated[float, Field(ge=0, le=45)] = 0.0
    envelope: EnvelopeSection = field(default_factory=EnvelopeSection)


@schema.section
@dataclass
class MockSection:
    """``mock:`` simulated iCub."""

    stop_deceleration: Annotated[float, Field(gt=0, le=100000)] = 2000.0  # deg/s^2


@schema.section
@dataclass
class CommandLogSection:
    """``command_log:`` every command and reply (memory, ROS log, optional file)."""

    max_entries: Annotated[int, Field(ge=1, le=10_000_000)] = 10000
    file: str = ""


@schema.section
@dataclass
class RosTopicsSection:
    """``ros.topics:`` trajectory_msgs/JointTrajectory topic per part."""

    head: str = "/icub/head/command"
    right_arm: str = "/icub/right_arm/command"


@schema.section
@dataclass
class RosSection:
    """``ros:`` the JointTrajectory backend (seconds)."""

    topics: RosTopicsSection = field(default_factory=RosTopicsSection)
    feedback_topic: str = ""
    feedback_timeout: Annotated[float, Field(gt=0, le=60)] = 0.5
    face_topic: str = "face_command"
    stop_duration: Annotated[float, Field(gt=0, le=10)] = 0.1


@schema.section
@dataclass
class RobotConfig:
    """config/icub.yaml: the controller node's configuration."""

    backend: Literal["mock", "yarp", "ros"] = "mock"
    decision_topic: str = "/recognizer/decision"
    signals_topic: str = "/recognizer/signals"
    joint_states_topic: str = "joint_states"
    reactions_file: str = ""
    world_frames: tuple[str, ...] = ("world",)
    root_frame: str = "root_link"
    face_frame: str = "head"
    root_in_world: RootInWorldSection = field(default_factory=RootInWorldSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    diagnostics_rate: Annotated[float, Field(gt=0, le=100)] = 1.0
    blinker: BlinkerSection = field(default_factory=BlinkerSection)
    parts: PartsSection = field(default_factory=PartsSection)
    home: HomeSection = field(default_factory=HomeSection)
    safety: SafetySection = field(default_factory=SafetySection)
    mock: MockSection = field(default_factory=MockSection)
    command_log: CommandLogSection = field(default_factory=CommandLogSection)
    yarp: YarpSection = field(default_factory=YarpSection)
    ros: RosSection = field(default_factory=RosSection)


# ---------------------------------------------------------------------------------------------- reactions.yaml
FacePart = Literal["mou", "eli", "leb", "reb", "all"]
Emotion = Literal["neu", "hap", "sad", "sur", "ang", "evi", "shy", "cun"]
RawCode = Annotated[str, Field(pattern=r"^[LRMS][0-9A-Fa-f]{2}$")]


@schema.section
@dataclass
class BlinkSection:
    """``blink:`` raw eyelid codes (robot specific) and the time closed (s)."""

    closed: RawCode = "S24"
    open: RawCode = "S48"
    closed_time: Annotated[float, Field(gt=0, le=2)] = 0.12


@schema.section
@dataclass
class WorkspaceSection:
    """``gaze.workspace:`` box of allowed reaction targets, robot root frame, metres."""

    min: Point = (-1.5, -1.0, -0.5)
    max: Point = (-0.1, 1.0, 1.0)


@schema.section
@dataclass
class GazeSection:
    """``gaze:`` how the head turns to the object (seconds, metres, degrees)."""

    mode: Literal["auto", "head_joints", "controller"] = "auto"
    duration: Annotated[float, Field(gt=0, le=30)] = 0.5
    settle_time: Annotated[float, Field(gt=0, le=30)] = 0.8
    neck_origin: Point = (-0.03, 0.0, 0.25)
    yaw_sign: Sign = 1.0
    pitch_sign: Sign = 1.0
    fixed: dict[str, Degrees] = field(
        default_factory=lambda: {"neck_roll": 0.0, "eyes_tilt": 0.0, "eyes_version": 0.0, "eyes_vergence": 10.0}
    )
    fallback_targets: dict[str, Point] = field(
        default_factory=lambda: {"LO": (-0.50, 0.17, 0.30), "RO": (-0.50, -0.17, 0.30)}
    )
    workspace: WorkspaceSection = field(default_factory=WorkspaceSection)


@schema.section
@dataclass
class PostureSection:
    """A named keyframe: part, joint targets (deg) and the move time (s)."""

    part: str
    duration: Annotated[float, Field(gt=0, le=60)]
    joints: dict[str, Degrees]


@schema.section
@dataclass
class CounterActionSection:
    """``counter_action:`` behaviour -> side, and object -> side -> keyframes."""

    side: dict[str, str]
    gestures: dict[str, dict[str, tuple[str, ...]]]


@schema.section
@dataclass
class SequenceStep:
    """One step of the reaction (``do`` one of expression, blink, gaze, posture, counter_action, hold, face_raw)."""

    do: Literal["expression", "blink", "gaze", "posture", "counter_action", "hold", "face_raw"]
    name: str = ""
    expression: str = ""
    posture: str = ""
    target: Literal["object"] = "object"
    wait: bool | None = None
    duration: Annotated[float, Field(gt=0, le=60)] | None = None
    codes: tuple[RawCode, ...] = ()


@schema.section
@dataclass
class MotionSection:
    """``motion:`` timeouts of waited moves and speeds (s, deg/s)."""

    timeout_factor: Annotated[float, Field(ge=1, le=100)] = 1.5
    timeout_margin: Annotated[float, Field(ge=0, le=60)] = 1.0
    min_speed: DegPerS = 1.0
    done_grace: Annotated[float, Field(ge=0, le=5)] = 0.05


@schema.section
@dataclass
class ReactionsConfig:
    """config/reactions.yaml: the reaction as data. ``postures``, ``counter_action`` and ``sequence`` are the
    reaction itself (no defaults); the rest has defaults."""

    postures: dict[str, PostureSection]
    counter_action: CounterActionSection
    sequence: list[SequenceStep]
    preemption: Literal["ignore", "preempt"] = "preempt"
    expressions: dict[str, dict[FacePart, Emotion]] = field(
        default_factory=lambda: {"surprise": {"leb": "sur", "reb": "sur"}, "neutral": {"leb": "neu", "reb": "neu"}}
    )
    blink: BlinkSection = field(default_factory=BlinkSection)
    gaze: GazeSection = field(default_factory=GazeSection)
    motion: MotionSection = field(default_factory=MotionSection)


def validate_robot(data, where: str = "") -> RobotConfig:
    """config/icub.yaml content (merged with overrides) -> RobotConfig; ConfigError names the key."""
    cfg = schema.validate(RobotConfig, data, where=where)
    b = cfg.blinker
    _check(b.min_interval <= b.max_interval, "blinker.min_interval", f"must be <= max_interval ({b.max_interval})")
    _check(bool(cfg.world_frames), "world_frames", "must list at least one frame")
    for part in ("head", "right_arm"):
        pc = getattr(cfg.parts, part)
        for j, (lo, hi) in pc.limits.items() if pc else ():
            _check(lo < hi, f"parts.{part}.limits.{j}", f"lower {lo} must be below upper {hi}")
        for j, (lo, hi) in getattr(cfg.safety.envelope, part).items():
            _check(lo <= hi, f"safety.envelope.{part}.{j}", f"lower {lo} must not exceed upper {hi}")
    return cfg


def validate_reactions(data, where: str = "reactions") -> ReactionsConfig:
    """config/reactions.yaml content -> ReactionsConfig; ConfigError names the key."""
    cfg = schema.validate(ReactionsConfig, data, where=where)
    ws = cfg.gaze.workspace
    for i, axis in enumerate("xyz"):
        _check(
            ws.min[i] < ws.max[i], f"{where}.gaze.workspace.min", f"{axis} {ws.min[i]} must be below max {ws.max[i]}"
        )
    _check(bool(cfg.sequence), f"{where}.sequence", "must list at least one step")
    for i, s in enumerate(cfg.sequence):
        if s.do == "hold":
            _check(s.duration is not None, f"{where}.sequence.{i}.duration", "a hold step needs a duration (s)")
    return cfg
