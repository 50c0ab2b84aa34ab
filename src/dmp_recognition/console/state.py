"""What the operator console shows, updated from messages: a pure state model (no rospy, no textual).

:class:`ConsoleState` is fed by the ROS client layer (callbacks run in rospy's threads), by the health checks,
the recorder and the training job; the textual app reads :meth:`ConsoleState.snapshot` at its refresh rate
and renders it (:mod:`dmp_recognition.console.render`). Messages are duck-typed (any object with the fields of
the ROS message), so tests feed real message classes or plain namespaces without a master.

Percent of motion at decision time
----------------------------------
The paper reports *when* a decision is made as the percentage of the (trimmed) motion observed. Online, the
length of the motion is only known when it ends. The console therefore shows the decision time since motion
onset (``Decision.latency``) at once, and fills in the percentage when the episode ends at rest:

    motion duration ~= elapsed time of the episode's last signals - rest_duration
    percent = 100 * latency / motion duration (at most 100)

where ``rest_duration`` is the recognizer's ``segmentation/rest_duration`` (the rest that ends an episode; read
from the parameter server when possible, else ``episodes.rest_duration`` of ``config/console.yaml``). An
episode ended by the maximum duration or by a reset has no known motion length: its percentage stays unknown.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

# RecognitionSignals.state codes (msg/RecognitionSignals.msg)
SIGNAL_STATES = {0: "IDLE", 1: "OBSERVING", 2: "DECIDED", 3: "REJECTED"}
ACTIVE_STATES = ("OBSERVING", "DECIDED")
# ReactionEvent.kind codes (msg/ReactionEvent.msg)
EVENT_KINDS = {0: "STARTED", 1: "STEP", 2: "DONE", 3: "REFUSED", 4: "PREEMPTED", 5: "ABORTED"}
# diagnostic_msgs/DiagnosticStatus levels
DIAG_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
LOG_LEVELS = ("info", "ok", "warn", "error")
ROLES = ("recognizer", "controller")
MAX_EPISODE_SLACK_S = 0.05   # an episode whose last elapsed time is this close to the maximum ended by it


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
    master: str = "unknown"       # unknown | up | down
    master_detail: str = ""
    ros_ready: bool = False       # rospy initialised and subscribed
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
    age: float | None = None          # s since the last frame (None: never)
    stale: bool = True
    frame_id: str = ""
    markers: list = field(default_factory=list)
    visible: int = 0
    total: int = 0
    drops: int = 0                    # frames missing in the driver sequence since the console started
    drops_window: int = 0             # ... within the rate window
    restarts: int = 0                 # backward jumps of the driver sequence (driver restarted)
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
    latency: float                    # s from motion onset to the decision
    frames: int
    mode: str
    wall: float                       # console receive time, s since the epoch
    percent: float | None = None      # percent of the motion observed at the decision (None: not known yet)
    motion_duration: float | None = None
    status: str = "pending"           # pending (episode running) | final | unknown (max duration / reset)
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
    bars_live: bool = False           # false: the bars are those of an episode that has ended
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
    reaction: str = ""                # current reaction ("" = none)
    step: str = ""                    # current reaction step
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
    min_per_class: int = 0                      # recommended minimum per class (0: none shown)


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
MOCAP_REDRAW_M = 0.005        # a marker moved by more than 5 mm since the mocap panel was last marked changed
JOINT_REDRAW_RAD = 0.0087     # a joint moved by more than 0.5 degree since the robot panel was last marked changed


def _moved(new: list, old: list | None, tol: float) -> bool:
    """True when ``new`` differs from ``old`` in length, in a NaN, or by more than ``tol`` in a value."""
    if old is None or len(new) != len(old):
        return True
    for a, b in zip(new, old):
        if (a != a) != (b != b) or abs(a - b) > tol:
            return True
    return False


class _RateMeter:
    """Arrival rate over a sliding window (monotonic seconds)."""

    def __init__(self, window: float) -> None:
        self.window = float(window)
        self.times: deque = deque()

    def add(self, t: float) -> None:
        self.times.append(t)
        self._trim(t)

    def _trim(self, now: float) -> None:
        while self.times and self.times[0] < now - self.window:
            self.times.popleft()

    def rate(self, now: float) -> float:
        self._trim(now)
        n = len(self.times)
        if n < 2:
            return 0.0
        span = max(now, self.times[-1]) - self.times[0]
        return (n - 1) / span if span > 0 else 0.0


def _values(status) -> dict:
    return {str(kv.key): str(kv.value) for kv in getattr(status, "values", [])}


def _float(text, default=None):
    try:
        v = float(text)
    except (TypeError, ValueError):
        return default
    return v


class ConsoleState:
    """Thread-safe state of the console panels (see the module docstring).

    Parameters
    ----------
    recognizer_node : str, optional (default: "/recognizer")
        Node name of the recognizer (its diagnostics are named ``<name without '/'>: <task>``).
    controller_node : str, optional (default: "/icub_controller")
    rate_window : float, optional (default: 2.0)
        Seconds over which input rates are measured.
    stale_after : float, optional (default: 1.0)
        Seconds without marker frames / signals after which a stream counts as stale.
    rest_duration : float, optional (default: 0.3)
        Seconds of rest that end an episode (fallback until the recognizer's parameter is known).
    max_episode_duration : float, optional (default: 5.0)
        Seconds (fallback until the recognizer's parameter is known).
    log_lines : int, optional (default: 2000)
        Event log entries kept.
    expected_rate : float, optional (default: 30.0)
        Mocap rate (Hz) shown for comparison.
    clock, wall : callable, optional
        Monotonic and wall clocks, s (injectable for tests).
    """

    def __init__(self, recognizer_node: str = "/recognizer", controller_node: str = "/icub_controller",
                 rate_window: float = 2.0, stale_after: float = 1.0, rest_duration: float = 0.3,
                 max_episode_duration: float = 5.0, log_lines: int = 2000, expected_rate: float = 30.0,
                 clock: Callable = time.monotonic, wall: Callable = time.time) -> None:
        self.clock, self.wall = clock, wall
        self.stale_after = float(stale_after)
        self.rest_duration = float(rest_duration)
        self.max_episode_duration = float(max_episode_duration)
        self.recognizer_node, self.controller_node = recognizer_node, controller_node
        self._diag_prefixes = {
            "recognizer": {recognizer_node.strip("/"), recognizer_node.rstrip("/").rsplit("/", 1)[-1]},
            "controller": {controller_node.strip("/"), controller_node.rstrip("/").rsplit("/", 1)[-1]},
        }
        self._lock = threading.RLock()
        self._log: deque = deque(maxlen=int(log_lines))
        self._seq = 0
        self._versions = {k: 0 for k in ("link", "mocap", "recognition", "robot", "recording", "training",
                                         "selection", "log")}
        self.link = LinkView(nodes={"recognizer": NodeView(recognizer_node), "controller": NodeView(controller_node)})
        self.mocap = MocapView(expected_rate_hz=float(expected_rate))
        self.recognition = RecognitionView()
        self.robot = RobotView()
        self.recording = RecordingView()
        self.training = TrainingView()
        self.selection = SelectionView()
        self._frame_rate = _RateMeter(rate_window)
        self._signal_rate = _RateMeter(rate_window)
        self._joint_rate = _RateMeter(rate_window)
        self._drop_times: deque = deque()
        self._rate_window = float(rate_window)
        self._last_frame_mono: float | None = None
        self._last_signal_mono: float | None = None
        self._last_joint_mono: float | None = None
        self._last_seq: int | None = None
        self._drawn_markers: list | None = None   # marker key / coordinates when mocap was last marked changed
        self._drawn_joints: list | None = None    # joint positions when robot was last marked changed
        self._active_episode: int | None = None
        self._last_elapsed = 0.0
        self._reset_requested = False
        self._joined_decided = False
        self._diag_levels: dict = {}
        self._diag_seen: dict = {}    # status name -> (level, message, values) last applied
        self._model_behaviours: list = []
        self._extra_behaviours: list = []
        self.recognizer_source: dict = {}   # LCM URL / channel / markers the recognizer listens to (its params)

    # ------------------------------------------------------------------ helpers
    def _touch(self, *panels: str) -> None:
        for p in panels:
            self._versions[p] += 1

    def log(self, level: str, source: str, text: str) -> LogEntry:
        """Append an event log entry (``level``: info, ok, warn or error) and return it."""
        if level not in LOG_LEVELS:
            raise ValueError(f"log level must be one of {LOG_LEVELS}, got {level!r}")
        with self._lock:
            self._seq += 1
            entry = LogEntry(self._seq, self.wall(), level, source, str(text))
            self._log.append(entry)
            self._touch("log")
            return entry

    def entries_since(self, seq: int) -> list:
        """Log entries with a sequence number above ``seq`` (oldest first)."""
        with self._lock:
            return [e for e in self._log if e.seq > seq]

    @property
    def versions(self) -> dict:
        """Change counters per panel (a panel needs a redraw when its counter changed)."""
        with self._lock:
            return dict(self._versions)

    # ------------------------------------------------------------------ links
    def set_master(self, uri: str, up: bool, detail: str = "") -> None:
        """Result of a master ping; logs transitions."""
        with self._lock:
            state = "up" if up else "down"
            old = self.link.master
            self.link.master_uri, self.link.master, self.link.master_detail = uri, state, detail
            if old != state:
                if up:
                    self.log("ok", "ros", f"ROS master at {uri} is reachable")
                else:
                    what = "lost" if old == "up" else "not reachable"
                    self.log("error", "ros", f"ROS master at {uri} {what}: {detail or 'no answer'} -- is the stack "
                                             f"running (roscore / make demo)?")
                    for node in self.link.nodes.values():
                        node.state, node.detail = "unknown", "master down"
            self._touch("link")

    def set_ros_ready(self, ready: bool, detail: str = "") -> None:
        """rospy initialised and subscribed (or not, with the reason)."""
        with self._lock:
            if ready and not self.link.ros_ready:
                self.log("ok", "ros", f"connected to ROS ({detail})" if detail else "connected to ROS")
            self.link.ros_ready, self.link.ros_detail = ready, detail
            self._touch("link")

    def set_node(self, role: str, state: str, detail: str = "") -> None:
        """Liveness of the recognizer or controller node (``up``, ``missing``, ``dead``, ``unknown``)."""
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        with self._lock:
            node = self.link.nodes[role]
            old = node.state
            node.state, node.detail = state, detail
            if old != state and state != "unknown":
                if state == "up":
                    self.log("ok", role, f"{role} node {node.name} is running")
                elif state == "dead" or old == "up":
                    self.log("error", role, f"{role} node {node.name} died ({detail})" if old == "up" else
                             f"{role} node {node.name} is not answering ({detail})")
                else:
                    self.log("warn", role, f"{role} node {node.name} is not running ({detail})")
            self._touch("link")

    def set_recognizer_params(self, params: dict) -> None:
        """Parameters read from the recognizer's private namespace (segmentation, upsilon, model_path, input,
        markers); its LCM input (URL, channel, marker names) becomes :attr:`recognizer_source`."""
        with self._lock:
            inp = params.get("input") or {}
            markers = params.get("markers") or {}
            objs = markers.get("objects")
            objs = list(objs.values()) if isinstance(objs, dict) else (list(objs) if objs else None)
            source = {"lcm_url": inp.get("lcm_url") or None, "channel": inp.get("channel") or None,
                      "wrist": markers.get("wrist") or None, "objects": objs}
            if any(source.values()) and source != self.recognizer_source:
                self.recognizer_source = source
                self.log("info", "recognizer", f"recognizer input: LCM {source['lcm_url'] or '(LCM default URL)'} "
                                               f"channel {source['channel'] or '?'}")
            seg = params.get("segmentation") or {}
            rd = _float(seg.get("rest_duration"))
            md = _float(seg.get("max_episode_duration"))
            if rd is not None and rd >= 0:
                self.rest_duration = rd
            if md is not None and md > 0:
                self.max_episode_duration = md
            r = self.recognition
            if r.threshold is None and _float(params.get("upsilon")) is not None:
                r.threshold = float(params["upsilon"])
            if not r.model and params.get("model_path"):
                r.model = str(params["model_path"])
            self._touch("recognition")

    # ------------------------------------------------------------------ mocap
    def on_marker_frame(self, msg) -> None:
        """A ``dmp_recognition/MarkerFrame`` (``~marker_frames``)."""
        now = self.clock()
        with self._lock:
            m = self.mocap
            m.frames += 1
            self._frame_rate.add(now)
            self._last_frame_mono = now
            m.frame_id = msg.header.frame_id
            seq = int(msg.sequence)
            if self._last_seq is not None:
                if seq > self._last_seq + 1:
                    gap = seq - self._last_seq - 1
                    m.drops += gap
                    self._drop_times.extend([now] * min(gap, 10_000))
                elif seq <= self._last_seq:
                    m.restarts += 1
                    self.log("warn", "mocap", f"driver sequence jumped back ({self._last_seq} -> {seq}): driver "
                                              f"restarted?")
            self._last_seq = seq
            markers = []
            tcm, led = list(msg.tcm_ids), list(msg.led_ids)
            for k, pos in enumerate(msg.positions):
                if k < len(msg.names) and msg.names[k]:
                    name = msg.names[k]
                else:
                    name = f"{tcm[k] if k < len(tcm) else '?'}:{led[k] if k < len(led) else '?'}"
                vis = bool(msg.visible[k]) if k < len(msg.visible) else False
                markers.append(MarkerView(name, vis, (float(pos.x), float(pos.y), float(pos.z))))
            m.markers = markers
            m.total = len(markers)
            m.visible = sum(mk.visible for mk in markers)
            key = [hash((mk.name, mk.visible)) for mk in markers] + [c for mk in markers if mk.visible
                                                                     for c in mk.position]
            if _moved(key, self._drawn_markers, MOCAP_REDRAW_M):
                self._drawn_markers = key
                self._touch("mocap")

    # ------------------------------------------------------------------ recognition
    def on_signals(self, msg) -> None:
        """A ``dmp_recognition/RecognitionSignals`` (``~signals``, one per processed frame)."""
        now = self.clock()
        with self._lock:
            r = self.recognition
            self._signal_rate.add(now)
            self._last_signal_mono = now
            r.messages += 1
            state = SIGNAL_STATES.get(int(msg.state), f"state {msg.state}")
            episode = int(msg.episode)
            was_live = r.bars_live
            r.mode = msg.mode or r.mode
            if state in ACTIVE_STATES:
                if self._active_episode is not None and episode != self._active_episode:
                    self._end_episode("missed end")
                if self._active_episode is None:
                    self._active_episode = episode
                    self._reset_requested = False
                    d = r.decision
                    # joined an episode that had already decided (console started or reconnected mid-episode)
                    self._joined_decided = state == "DECIDED" and (d is None or d.episode != episode)
                self._last_elapsed = max(float(msg.elapsed), 0.0)
                r.elapsed, r.frames = float(msg.elapsed), int(msg.frames)
                if msg.signals:
                    errs = list(msg.cumulative_errors)
                    r.bars = [BarView(b, o, float(s), float(errs[k]) if k < len(errs) else math.nan)
                              for k, (b, o, s) in enumerate(zip(msg.behaviours, msg.objects, msg.signals))]
                    r.bars_episode, r.bars_live = episode, True
            else:
                if self._active_episode is not None:
                    if state == "REJECTED":
                        self._last_elapsed = max(self._last_elapsed, float(msg.elapsed))
                        if msg.signals:
                            r.bars = [BarView(b, o, float(s)) for b, o, s in
                                      zip(msg.behaviours, msg.objects, msg.signals)]
                    self._end_episode("rejected" if state == "REJECTED" else "rest")
                r.bars_live = False
            shown = (episode, state, r.bars_live)
            if state in ACTIVE_STATES or shown != (r.episode, r.state, was_live):
                self._touch("recognition")  # an idle frame that changes nothing shown waits for the periodic redraw
            r.episode, r.state = episode, state

    def _end_episode(self, how: str) -> None:
        r = self.recognition
        ep = self._active_episode
        self._active_episode = None
        last = self._last_elapsed
        d = r.decision if r.decision is not None and r.decision.episode == ep else None
        if self._reset_requested:
            reason = "reset"
        elif last >= self.max_episode_duration - MAX_EPISODE_SLACK_S:
            reason = "max duration"
        elif how == "missed end":
            reason = "unknown (end not seen)"
        else:
            reason = "rest"
        self._reset_requested = False
        motion = last - self.rest_duration
        if d is None and self._joined_decided:
            r.last_episode = f"episode {ep}: decided before the console saw its decision ({reason})"
            self.log("info", "recognizer", f"episode {ep} ended ({reason}); its decision was made before the "
                                           f"console connected")
            return
        if d is None:
            r.last_episode = f"episode {ep}: no decision ({reason}, {last:.2f} s)"
            self.log("warn", "recognizer", f"episode {ep} ended without a decision ({reason}, {last:.2f} s after "
                                           f"onset)")
            return
        d.end_reason = reason
        if how == "rejected":  # the recognizer rejected the episode after deciding (rest check): retracted
            d.status, d.end_reason = "retracted", "no known action"
            r.last_episode = f"episode {ep}: {d.behaviour}/{d.object} RETRACTED: no known action"
            self.log("warn", "recognizer", f"episode {ep} ended rejected: its decision {d.behaviour} on {d.object} "
                                           "is retracted (no known action)")
            return
        if reason == "rest" and motion > 0:
            d.motion_duration = motion
            d.percent = min(100.0, 100.0 * d.latency / motion)
            d.status = "final"
            r.last_episode = (f"episode {ep}: {d.behaviour}/{d.object} at {d.latency:.2f} s = {d.percent:.0f} % "
                              f"of a {motion:.2f} s motion")
            self.log("info", "recognizer", f"episode {ep} ended at rest: motion ~{motion:.2f} s, decision "
                                           f"{d.behaviour} on {d.object} at {d.latency:.2f} s = {d.percent:.0f} % "
                                           f"of the motion")
        else:
            d.status = "unknown"
            r.last_episode = f"episode {ep}: {d.behaviour}/{d.object} at {d.latency:.2f} s ({reason}: % unknown)"
            self.log("info", "recognizer", f"episode {ep} ended ({reason}); % of motion unknown")

    def on_decision(self, msg) -> None:
        """A ``dmp_recognition/Decision`` (``~decision``, one per episode)."""
        with self._lock:
            d = DecisionView(episode=int(msg.episode), behaviour=msg.behaviour, object=msg.object,
                             ratio=float(msg.ratio), threshold=float(msg.threshold), latency=float(msg.latency),
                             frames=int(msg.frames), mode=msg.mode, wall=self.wall())
            self.recognition.decision = d
            if math.isfinite(d.threshold):
                self.recognition.threshold = d.threshold
            self.log("ok", "recognizer", f"DECISION episode {d.episode}: {d.behaviour} on {d.object} "
                                         f"{d.latency:.3f} s after onset (ratio {d.ratio:.2f}, Upsilon "
                                         f"{d.threshold:g}, {d.frames} frames)")
            self._touch("recognition")

    def expect_episode_reset(self) -> None:
        """The console asked the recognizer to reset: the running episode ends by reset, not rest."""
        with self._lock:
            if self._active_episode is not None:
                self._reset_requested = True

    def set_threshold_shown(self, value: float) -> None:
        """Upsilon confirmed by ``~set_threshold``."""
        with self._lock:
            self.recognition.threshold = float(value)
            self._touch("recognition")

    def set_model_shown(self, path: str, behaviours: list) -> None:
        """Model confirmed by ``~load_model``; its behaviours become label choices."""
        with self._lock:
            self.recognition.model = path
            self.recognition.behaviours = list(behaviours)
            self._model_behaviours = list(behaviours)
            self._refresh_choices()
            self._touch("recognition")

    # ------------------------------------------------------------------ diagnostics
    def _role_of(self, name: str) -> tuple:
        prefix, sep, task = name.partition(": ")
        if not sep:
            return None, name
        for role, prefixes in self._diag_prefixes.items():
            if prefix in prefixes:
                return role, task
        return None, task

    def on_diagnostics(self, msg) -> None:
        """A ``diagnostic_msgs/DiagnosticArray`` (``/diagnostics``)."""
        with self._lock:
            for st in msg.status:
                role, task = self._role_of(st.name)
                if role is None:
                    continue
                level = DIAG_LEVELS.get(int(st.level), str(st.level))
                old = self._diag_levels.get(st.name)
                self._diag_levels[st.name] = level
                if old is not None and old != level:
                    lv = {"OK": "ok", "WARN": "warn"}.get(level, "error")
                    self.log(lv, role, f"{st.name}: {level} {st.message}")
                elif old is None and level not in ("OK",):
                    self.log("warn" if level == "WARN" else "error", role, f"{st.name}: {level} {st.message}")
                vals = _values(st)
                seen = (level, st.message, tuple(sorted((str(k), str(v)) for k, v in vals.items())))
                if self._diag_seen.get(st.name) == seen:
                    continue  # the same status again (published at 1 Hz): nothing shown changes
                self._diag_seen[st.name] = seen
                if role == "recognizer":
                    self._recognizer_diag(task, level, st.message, vals)
                else:
                    self._controller_diag(task, level, st.message, vals)

    def _recognizer_diag(self, task: str, level: str, message: str, vals: dict) -> None:
        if task == "input":
            m = self.mocap
            m.input_level, m.input_message, m.input_values = level, message, vals
            self._touch("mocap")
        elif task == "driver":
            m = self.mocap
            m.driver_level, m.driver_message, m.driver_values = level, message, vals
            self._touch("mocap")
        elif task == "episodes":
            r = self.recognition
            r.episodes_level, r.episodes_message = level, message
            thr = _float(vals.get("Threshold (Upsilon)"))
            if thr is not None:
                r.threshold = thr
            r.model = vals.get("Model", r.model)
            if vals.get("Behaviours"):
                r.behaviours = [b.strip() for b in vals["Behaviours"].split(",") if b.strip()]
                if r.behaviours != self._model_behaviours:
                    self._model_behaviours = list(r.behaviours)
                    self._refresh_choices()
            r.pending_change = vals.get("Change pending (applies at episode end)", "False") == "True"
            r.mode = vals.get("Mode", r.mode)
            self._touch("recognition")

    def _controller_diag(self, task: str, level: str, message: str, vals: dict) -> None:
        if task != "safety":
            return
        rb = self.robot
        rb.safety_level, rb.safety_message = level, message
        rb.backend = vals.get("backend", rb.backend)
        rb.arm_message = vals.get("arm_message", rb.arm_message)
        rb.estop_reason = vals.get("estop_reason", rb.estop_reason)
        if rb.armed is None and "armed" in vals:
            rb.armed = vals["armed"] == "True"
        if rb.estopped is None and "estop" in vals:
            rb.estopped = vals["estop"] == "True"
        if not rb.reaction and vals.get("reaction"):
            rb.reaction = vals["reaction"]
        self._touch("robot")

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
            self.robot.joints = [JointView(n, float(p), float(vel[k]) if k < len(vel) else math.nan)
                                 for k, (n, p) in enumerate(zip(msg.name, msg.position))]
            self._joint_rate.add(now)
            self._last_joint_mono = now
            key = [hash(tuple(msg.name))] + [j.position for j in self.robot.joints]
            if _moved(key, self._drawn_joints, JOINT_REDRAW_RAD):
                self._drawn_joints = key
                self._touch("robot")

    def on_face_state(self, msg) -> None:
        """``dmp_recognition/FaceState``."""
        with self._lock:
            eyes = "open" if msg.eyelids_open else "closed"
            self.robot.face = (f"eyebrows {msg.left_eyebrow}/{msg.right_eyebrow}, mouth {msg.mouth}, eyelids "
                               f"{msg.eyelids} ({eyes}), {msg.blinks} blinks")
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

    # ------------------------------------------------------------------ recording / training / selection
    def update_recording(self, **fields) -> None:
        """Set fields of :class:`RecordingView`."""
        with self._lock:
            for k, v in fields.items():
                if not hasattr(self.recording, k):
                    raise AttributeError(f"RecordingView has no field {k!r}")
                setattr(self.recording, k, v)
            self._touch("recording")

    def update_training(self, **fields) -> None:
        """Set fields of :class:`TrainingView`."""
        with self._lock:
            for k, v in fields.items():
                if not hasattr(self.training, k):
                    raise AttributeError(f"TrainingView has no field {k!r}")
                setattr(self.training, k, v)
            self._touch("training")

    def set_choices(self, behaviours: list, objects: list) -> None:
        """Label choices from the configuration (merged with the model's behaviours)."""
        with self._lock:
            self._extra_behaviours = list(behaviours)
            self.selection.objects = list(objects)
            self._refresh_choices()
            if not self.selection.object and objects:
                self.selection.object = objects[0]
            self._touch("selection")

    def _refresh_choices(self) -> None:
        merged = list(self._model_behaviours)
        merged += [b for b in self._extra_behaviours if b not in merged]
        self.selection.behaviours = merged
        if not self.selection.behaviour and merged:
            self.selection.behaviour = merged[0]
        self._touch("selection")

    def select(self, behaviour: str | None = None, obj: str | None = None) -> None:
        """Choose the label of the next recording (any name; the choices are suggestions)."""
        with self._lock:
            if behaviour is not None:
                self.selection.behaviour = behaviour
            if obj is not None:
                self.selection.object = obj
            self._touch("selection")

    def cycle_selection(self, which: str) -> str:
        """Next behaviour (``which="behaviour"``) or object among the choices; returns the new value."""
        with self._lock:
            s = self.selection
            choices, cur = (s.behaviours, s.behaviour) if which == "behaviour" else (s.objects, s.object)
            if not choices:
                return cur
            nxt = choices[(choices.index(cur) + 1) % len(choices)] if cur in choices else choices[0]
            self.select(**({"behaviour": nxt} if which == "behaviour" else {"obj": nxt}))
            return nxt

    # ------------------------------------------------------------------ snapshot
    def snapshot(self) -> Snapshot:
        """Deep copy of every panel with rates and ages computed now."""
        now = self.clock()
        with self._lock:
            m = self.mocap
            m.rate_hz = self._frame_rate.rate(now)
            m.age = None if self._last_frame_mono is None else now - self._last_frame_mono
            m.stale = m.age is None or m.age > self.stale_after
            if m.stale:
                m.rate_hz = 0.0
            while self._drop_times and self._drop_times[0] < now - self._rate_window:
                self._drop_times.popleft()
            m.drops_window = len(self._drop_times)
            r = self.recognition
            r.rate_hz = self._signal_rate.rate(now)
            r.age = None if self._last_signal_mono is None else now - self._last_signal_mono
            r.stale = r.age is None or r.age > self.stale_after
            if r.stale:
                r.rate_hz = 0.0
            rb = self.robot
            rb.joint_rate_hz = self._joint_rate.rate(now)
            rb.joint_age = None if self._last_joint_mono is None else now - self._last_joint_mono
            return Snapshot(link=copy.deepcopy(self.link), mocap=copy.deepcopy(m), recognition=copy.deepcopy(r),
                            robot=copy.deepcopy(rb), recording=copy.deepcopy(self.recording),
                            training=copy.deepcopy(self.training), selection=copy.deepcopy(self.selection),
                            versions=dict(self._versions))
