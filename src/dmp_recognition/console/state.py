"""What the operator console shows, updated from messages: a pure state model (no rospy, no textual).

:class:`ConsoleState` is fed by the ROS client layer (callbacks run in rospy's threads), by the health checks,
the recorder and the training job; the textual app reads :meth:`ConsoleState.snapshot` at its refresh rate
and renders it (:mod:`dmp_recognition.console.render`). Messages are duck-typed (any object with the fields of
the ROS message), so tests feed real message classes or plain namespaces without a master.

One module per panel holds that panel's message handlers (``state_link``, ``state_mocap``,
``state_recognition`` — with the % of motion at decision time —, ``state_robot``, ``state_workflow``);
their views are in :mod:`dmp_recognition.console.views`. This class joins them with the shared lock, the
change counters (``versions``), the event log, the diagnostics router and the snapshot.
"""

from __future__ import annotations

import copy
import threading
import time
from collections import deque
from collections.abc import Callable

from dmp_recognition.console.state_link import LinkPanel
from dmp_recognition.console.state_mocap import MocapPanel
from dmp_recognition.console.state_recognition import RecognitionPanel
from dmp_recognition.console.state_robot import RobotPanel
from dmp_recognition.console.state_workflow import WorkflowPanel
from dmp_recognition.console.views import (
    DIAG_LEVELS,
    LOG_LEVELS,
    LinkView,
    LogEntry,
    MocapView,
    NodeView,
    RecognitionView,
    RecordingView,
    RobotView,
    SelectionView,
    Snapshot,
    TrainingView,
    _float,
    _values,
)
from dmp_recognition.rate_meter import RateMeter
from dmp_recognition.recognition import episodes as ep


class ConsoleState(LinkPanel, MocapPanel, RecognitionPanel, RobotPanel, WorkflowPanel):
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
    diagnostics_timeout : float, optional (default: 3.0)
        Seconds without a fresh ``/diagnostics`` status after which its line (input, driver, episodes, safety) is
        shown as STALE instead of its last level; at once when the ROS master goes down.
    clock, wall : callable, optional
        Monotonic and wall clocks, s (injectable for tests).
    """

    def __init__(
        self,
        recognizer_node: str = "/recognizer",
        controller_node: str = "/icub_controller",
        rate_window: float = 2.0,
        stale_after: float = 1.0,
        rest_duration: float = ep.REST_DURATION_S,
        max_episode_duration: float = ep.MAX_EPISODE_DURATION_S,
        log_lines: int = 2000,
        expected_rate: float = 30.0,
        diagnostics_timeout: float = 3.0,
        clock: Callable = time.monotonic,
        wall: Callable = time.time,
    ) -> None:
        self.clock, self.wall = clock, wall
        self.diagnostics_timeout = float(diagnostics_timeout)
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
        self._versions = {
            k: 0 for k in ("link", "mocap", "recognition", "robot", "recording", "training", "selection", "log")
        }
        self.link = LinkView(nodes={"recognizer": NodeView(recognizer_node), "controller": NodeView(controller_node)})
        self.mocap = MocapView(expected_rate_hz=float(expected_rate))
        self.recognition = RecognitionView()
        self.robot = RobotView()
        self.recording = RecordingView()
        self.training = TrainingView()
        self.selection = SelectionView()
        self._frame_rate = RateMeter(rate_window, clock=clock)
        self._signal_rate = RateMeter(rate_window, clock=clock)
        self._joint_rate = RateMeter(rate_window, clock=clock)
        self._drop_times: deque = deque()
        self._rate_window = float(rate_window)
        self._last_frame_mono: float | None = None
        self._last_signal_mono: float | None = None
        self._last_joint_mono: float | None = None
        self._last_seq: int | None = None
        self._drawn_markers: list | None = None  # marker key / coordinates when mocap was last marked changed
        self._drawn_joints: list | None = None  # joint positions when robot was last marked changed
        self._active_episode: int | None = None
        self._last_elapsed = 0.0
        self._reset_requested = False
        self._joined_decided = False
        self._diag_levels: dict = {}
        self._diag_seen: dict = {}  # status name -> (level, message, values) last applied
        self._diag_time: dict = {}  # (role, task) -> clock time of its last status (cleared when the master goes)
        self._listeners: list = []  # called (no arguments, under the state lock) whenever a panel changes
        self._model_behaviours: list = []
        self._extra_behaviours: list = []
        self.recognizer_source: dict = {}  # LCM URL / channel / markers the recognizer listens to (its params)

    # ------------------------------------------------------------------ helpers
    def _touch(self, *panels: str) -> None:
        for p in panels:
            self._versions[p] += 1
        for fn in self._listeners:
            fn()

    def add_listener(self, fn: Callable[[], None]) -> None:
        """Call ``fn()`` whenever a panel changes (from the thread that changed it, holding the state lock: it must
        return at once and not call back into the state; the app posts itself a message)."""
        with self._lock:
            self._listeners.append(fn)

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
        now = self.clock()
        with self._lock:
            for st in msg.status:
                role, task = self._role_of(st.name)
                if role is None:
                    continue
                last = self._diag_time.get((role, task))
                self._diag_time[role, task] = now
                if last is None or now - last > self.diagnostics_timeout:
                    self._diag_seen.pop(st.name, None)  # fresh again after a silence: redraw the line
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

    # ------------------------------------------------------------------ snapshot
    def snapshot(self) -> Snapshot:
        """Deep copy of every panel with rates and ages computed now."""
        now = self.clock()
        with self._lock:
            m = self.mocap
            m.rate_hz = self._frame_rate.rate(now=now)
            m.age = None if self._last_frame_mono is None else now - self._last_frame_mono
            m.stale = m.age is None or m.age > self.stale_after
            if m.stale:
                m.rate_hz = 0.0
            while self._drop_times and self._drop_times[0] < now - self._rate_window:
                self._drop_times.popleft()
            m.drops_window = len(self._drop_times)
            r = self.recognition
            r.rate_hz = self._signal_rate.rate(now=now)
            r.age = None if self._last_signal_mono is None else now - self._last_signal_mono
            r.stale = r.age is None or r.age > self.stale_after
            if r.stale:
                r.rate_hz = 0.0
            rb = self.robot
            rb.joint_rate_hz = self._joint_rate.rate(now=now)
            rb.joint_age = None if self._last_joint_mono is None else now - self._last_joint_mono
            snap = Snapshot(
                link=copy.deepcopy(self.link),
                mocap=copy.deepcopy(m),
                recognition=copy.deepcopy(r),
                robot=copy.deepcopy(rb),
                recording=copy.deepcopy(self.recording),
                training=copy.deepcopy(self.training),
                selection=copy.deepcopy(self.selection),
                versions=dict(self._versions),
            )
            self._mark_stale_diagnostics(snap, now)
            return snap

    def _mark_stale_diagnostics(self, snap: Snapshot, now: float) -> None:
        """In ``snap``: every diagnostics line without a fresh status within :attr:`diagnostics_timeout` seconds
        (or since the master went down) shows STALE and its last level, never a stale OK."""
        lines = (
            (snap.mocap, "input", ("recognizer", "input")),
            (snap.mocap, "driver", ("recognizer", "driver")),
            (snap.recognition, "episodes", ("recognizer", "episodes")),
            (snap.robot, "safety", ("controller", "safety")),
        )
        for view, name, key in lines:
            level = getattr(view, f"{name}_level")
            if not level:
                continue  # never received: the line is not shown
            last = self._diag_time.get(key)
            if last is not None and now - last <= self.diagnostics_timeout:
                continue
            why = (
                "no diagnostics since the ROS master went down"
                if last is None
                else f"no diagnostics for {now - last:.0f} s"
            )
            setattr(view, f"{name}_level", "STALE")
            setattr(view, f"{name}_message", f"{why} (last: {level} {getattr(view, f'{name}_message')})")
