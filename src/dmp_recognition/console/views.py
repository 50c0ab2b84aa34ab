"""The console's panel views (plain dataclasses the state fills and the renderers read), the message
codes, and the small helpers the panel state modules share."""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from dmp_recognition.rate_meter import RateMeter

# RecognitionSignals.state codes (msg/RecognitionSignals.msg)
SIGNAL_STATES = {0: "IDLE", 1: "OBSERVING", 2: "DECIDED", 3: "REJECTED"}
ACTIVE_STATES = ("OBSERVING", "DECIDED")
# ReactionEvent.kind codes (msg/ReactionEvent.msg)
EVENT_KINDS = {0: "STARTED", 1: "STEP", 2: "DONE", 3: "REFUSED", 4: "PREEMPTED", 5: "ABORTED"}
# diagnostic_msgs/DiagnosticStatus levels
DIAG_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
LOG_LEVELS = ("info", "ok", "warn", "error")
ROLES = ("recognizer", "controller")
MAX_EPISODE_SLACK_S = 0.05  # an episode whose last elapsed time is this close to the maximum ended by it


@dataclass
class LogEntry:
    """One line of the event log: sequence number, wall time (s since the epoch), level, source, text."""

    seq: int
    wall: float
    level: str
    source: str
    text: str


@dataclass
class NodeView:
    """Liveness of one node: ``unknown`` (not checked yet), ``up``, ``missing`` (not registered with the
    master) or ``dead`` (registered but its XML-RPC server does not answer)."""

    name: str
    state: str = "unknown"
    detail: str = ""


@dataclass
class LinkView:
    """Connection to the ROS graph."""

    master_uri: str = ""
    master: str = "unknown"  # unknown | up | down
    master_detail: str = ""
    ros_ready: bool = False  # rospy initialised and subscribed
    ros_detail: str = "connecting"
    nodes: dict = field(default_factory=dict)


@dataclass
class MarkerView:
    """One marker of the last marker frame (position in metres, NaN when not visible)."""

    name: str
    visible: bool
    position: tuple


@dataclass
class MocapView:
    """Mocap input panel: the recognizer's bridged ``~marker_frames`` and its input / driver diagnostics."""

    frames: int = 0
    rate_hz: float = 0.0
    age: float | None = None  # s since the last frame (None: never)
    stale: bool = True
    frame_id: str = ""
    markers: list = field(default_factory=list)
    visible: int = 0
    total: int = 0
    drops: int = 0  # frames missing in the driver sequence since the console started
    drops_window: int = 0  # ... within the rate window
    restarts: int = 0  # backward jumps of the driver sequence (driver restarted)
    input_level: str = ""
    input_message: str = ""
    input_values: dict = field(default_factory=dict)
    driver_level: str = ""
    driver_message: str = ""
    driver_values: dict = field(default_factory=dict)
    expected_rate_hz: float = 30.0


@dataclass
class BarView:
    """One hypothesis: behaviour applied to object, its recognition signal in [0, 1] and score."""

    behaviour: str
    object: str
    signal: float
    error: float = math.nan


@dataclass
class DecisionView:
    """The last decision (``Decision`` message) and, once its episode ended, the percent of motion."""

    episode: int
    behaviour: str
    object: str
    ratio: float
    threshold: float
    latency: float  # s from motion onset to the decision
    frames: int
    mode: str
    wall: float  # console receive time, s since the epoch
    percent: float | None = None  # percent of the motion observed at the decision (None: not known yet)
    motion_duration: float | None = None
    status: str = "pending"  # pending (episode running) | final | unknown (max duration / reset)
    end_reason: str = ""


@dataclass
class RecognitionView:
    """Recognition panel."""

    episode: int = 0
    state: str = "-"
    mode: str = ""
    elapsed: float = 0.0
    frames: int = 0
    bars: list = field(default_factory=list)
    bars_episode: int = 0
    bars_live: bool = False  # false: the bars are those of an episode that has ended
    rate_hz: float = 0.0
    age: float | None = None
    stale: bool = True
    messages: int = 0
    threshold: float | None = None
    model: str = ""
    behaviours: list = field(default_factory=list)
    pending_change: bool = False
    decision: DecisionView | None = None
    last_episode: str = ""
    episodes_level: str = ""
    episodes_message: str = ""


@dataclass
class JointView:
    """One joint of ``/joint_states`` (radians, rad/s)."""

    name: str
    position: float
    velocity: float = math.nan


@dataclass
class RobotView:
    """Robot panel."""

    backend: str = ""
    armed: bool | None = None
    estopped: bool | None = None
    estop_reason: str = ""
    arm_message: str = ""
    reaction: str = ""  # current reaction ("" = none)
    step: str = ""  # current reaction step
    last_event: str = ""
    joints: list = field(default_factory=list)
    joint_rate_hz: float = 0.0
    joint_age: float | None = None
    face: str = ""
    safety_level: str = ""
    safety_message: str = ""


@dataclass
class RecordingView:
    """Recording of a demonstration (``phase``: idle, settling, waiting, moving, saving, done, failed,
    cancelled)."""

    phase: str = "idle"
    behaviour: str = ""
    object: str = ""
    folder: str = ""
    source: str = ""
    frames: int = 0
    speed: float = 0.0
    message: str = ""
    trials: int = 0
    last_trial: str = ""
    counts: dict = field(default_factory=dict)  # (behaviour, object) -> trials in the folder
    min_per_class: int = 0  # recommended minimum per class (0: none shown)


@dataclass
class TrainingView:
    """Retraining of the behaviour library (``phase``: idle, starting, running, done, failed, cancelled)."""

    phase: str = "idle"
    progress: float = 0.0
    done: int = 0
    total: int = 0
    message: str = ""
    model_path: str = ""
    elapsed: float = 0.0


@dataclass
class SelectionView:
    """Label chosen for the next recording and the choices offered."""

    behaviour: str = ""
    object: str = ""
    behaviours: list = field(default_factory=list)
    objects: list = field(default_factory=list)


@dataclass
class Snapshot:
    """Everything the panels show at one instant (deep copies; safe to read in the UI thread)."""

    link: LinkView
    mocap: MocapView
    recognition: RecognitionView
    robot: RobotView
    recording: RecordingView
    training: TrainingView
    selection: SelectionView
    versions: dict


# At rest the stream keeps changing in its last digits (marker noise, joint jitter): a panel is marked changed
# only when what it shows moves by more than this, or its markers' / joints' set changes; the app's periodic
# redraw (every AGE_REFRESH_S) shows the small changes. This is what keeps the console cheap while nothing happens.
MOCAP_REDRAW_M = 0.005  # a marker moved by more than 5 mm since the mocap panel was last marked changed
JOINT_REDRAW_RAD = 0.0087  # a joint moved by more than 0.5 degree since the robot panel was last marked changed


def _moved(new: list, old: list | None, tol: float) -> bool:
    """True when ``new`` differs from ``old`` in length, in a NaN, or by more than ``tol`` in a value."""
    if old is None or len(new) != len(old):
        return True
    for a, b in zip(new, old):
        if (a != a) != (b != b) or abs(a - b) > tol:
            return True
    return False


def _count(meter: RateMeter, now: float, last: float | None, stale_after: float) -> None:
    """Count one message at ``now`` (s). The first message of a stream that starts or resumes after
    ``stale_after`` seconds of silence restarts the meter at its time instead, so the rate is the intervals of
    the new stream only (n - 1 messages over their span, not diluted by the silence)."""
    if last is None or now - last > stale_after:
        meter.reset(now=now)
        return
    meter.tick(now=now)


def _values(status) -> dict:
    return {str(kv.key): str(kv.value) for kv in getattr(status, "values", [])}


def _float(text, default=None):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return default
    return v


class PanelState:
    """What the panel modules share, set up by :class:`~dmp_recognition.console.state.ConsoleState` (declared
    here for the reader and the type checker; no values)."""

    _lock: threading.RLock
    clock: Callable[[], float]
    wall: Callable[[], float]
    rest_duration: float
    stale_after: float
    diagnostics_timeout: float
    _diag_time: dict
    max_episode_duration: float
    link: LinkView
    mocap: MocapView
    recognition: RecognitionView
    robot: RobotView
    recording: RecordingView
    training: TrainingView
    selection: SelectionView
    recognizer_source: dict
    _frame_rate: RateMeter
    _signal_rate: RateMeter
    _joint_rate: RateMeter
    _drop_times: deque
    _last_frame_mono: float | None
    _last_signal_mono: float | None
    _last_joint_mono: float | None
    _last_seq: int | None
    _drawn_markers: list | None
    _drawn_joints: list | None
    _active_episode: int | None
    _last_elapsed: float
    _reset_requested: bool
    _joined_decided: bool
    _model_behaviours: list
    _extra_behaviours: list

    def _touch(self, *panels: str) -> None:
        raise NotImplementedError

    def log(self, level: str, source: str, text: str) -> LogEntry:
        """Append an event log entry (ConsoleState)."""
        raise NotImplementedError

    def _refresh_choices(self) -> None:
        raise NotImplementedError
