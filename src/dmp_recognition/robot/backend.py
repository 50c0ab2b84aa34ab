"""The one interface every robot backend implements (mock, YARP, ROS trajectories), and the command log.

A backend is *unguarded*: it sends what it is told. Safety (arming, e-stop, limits, ownership) lives in
:mod:`dmp_recognition.robot.safety` and :class:`dmp_recognition.robot.controller.RobotController`, which is the
only caller of the motion methods. Units: degrees and degrees/second, metres for gaze points (robot root frame).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from dmp_recognition.robot.errors import UnsupportedCommand
from dmp_recognition.robot.model import FaceState, PartSpec

log = logging.getLogger("dmp_recognition.robot")


@dataclass
class LogEntry:
    """One line of the command log.

    Attributes
    ----------
    perf : float
        ``time.perf_counter()`` when logged, seconds (for latency measurements).
    t : float
        Backend clock time, seconds.
    direction : str
        ``"sent"``, ``"recv"``, ``"stale"`` (a reply read before the next message: it came late or unasked),
        ``"fail"`` (a timeout, a closed or refused connection, a command that could not be delivered) or ``"note"``.
    target : str
        Port name or part the line concerns.
    text : str
        The command or reply text.
    wall : float
        Wall-clock time (``time.time()``, seconds since the epoch) when logged.
    """

    perf: float
    t: float
    direction: str
    target: str
    text: str
    wall: float = 0.0

    @property
    def iso(self) -> str:
        """Wall-clock time as ISO 8601 UTC with microseconds."""
        return datetime.fromtimestamp(self.wall, UTC).isoformat(timespec="microseconds")


class CommandLog:
    """Bounded, thread-safe log of every command sent and reply received, mirrored to a logger and a file.

    Parameters
    ----------
    max_entries : int, optional (default: 10000)
        Entries kept in memory (oldest dropped first).
    path : str, optional
        File to append every entry to (one tab-separated line each: ISO wall-clock time, backend time, direction,
        target, text); None for none.
    clock : callable, optional
        Returns the backend time in seconds (default ``time.monotonic``).
    """

    def __init__(self, max_entries: int = 10000, path: str | None = None, clock=None):
        self._entries: deque = deque(maxlen=int(max_entries))
        self._lock = threading.Lock()
        self._clock = clock or time.monotonic
        self._file = open(path, "a", encoding="utf-8") if path else None  # noqa: SIM115
        self._listeners: list = []

    def add_listener(self, fn) -> None:
        """Call ``fn(entry)`` for every new entry (kept light: runs in the sender's thread)."""
        self._listeners.append(fn)

    def add(self, direction: str, target: str, text: str) -> LogEntry:
        """Append one entry and return it."""
        e = LogEntry(time.perf_counter(), self._clock(), direction, target, text, time.time())
        with self._lock:
            self._entries.append(e)
            if self._file is not None:
                self._file.write(f"{e.iso}\t{e.t:.6f}\t{direction}\t{target}\t{text}\n")
                self._file.flush()
        if direction == "fail":
            log.warning("%s: %s", target, text)
        else:
            log.debug("%s %s %s", direction, target, text)
        for fn in self._listeners:
            fn(e)
        return e

    def entries(self, direction: str | None = None, target: str | None = None) -> list:
        """Snapshot of the entries, optionally filtered by direction and target."""
        with self._lock:
            out = list(self._entries)
        return [
            e for e in out if (direction is None or e.direction == direction) and (target is None or e.target == target)
        ]

    def clear(self) -> None:
        """Drop every entry kept in memory."""
        with self._lock:
            self._entries.clear()

    def close(self) -> None:
        """Close the log file, if any."""
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


class RobotBackend:
    """Interface of a robot backend. Subclasses implement the motion, state, face and gaze methods.

    Attributes
    ----------
    kind : str
        ``"mock"``, ``"yarp"`` or ``"ros"``.
    is_real : bool
        True when commands reach a physical robot (such backends start disarmed).
    has_gaze_controller : bool
        True when :meth:`look_at` is available (a gaze controller drives the head).
    command_log : CommandLog
        Every command sent and reply received.
    """

    kind = "abstract"
    is_real = False
    has_gaze_controller = False

    def __init__(self, specs: dict, command_log: CommandLog | None = None):
        self.specs: dict = dict(specs)
        self.command_log = command_log or CommandLog()

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        """Open connections and read what the robot reports (limits); idempotent."""

    def close(self) -> None:
        """Release every connection."""
        self.command_log.close()

    def prepare_stop(self) -> list:
        """Make the stop path ready before motion is allowed (called when arming); returns warnings (str)."""
        return []

    def parts(self) -> tuple:
        """Names of the controlboard parts (``"head"``, ``"right_arm"``)."""
        return tuple(self.specs)

    def spec(self, part: str) -> PartSpec:
        """PartSpec (joint names, limits) of ``part``."""
        return self.specs[part]

    def hardware_limits(self, part: str) -> tuple | None:
        """(lower, upper) limits in degrees as read from the robot, or None when this backend cannot read them."""
        return None

    # ------------------------------------------------------------------ state
    def positions(self, part: str) -> np.ndarray:
        """Encoder positions of ``part``, degrees (raises BackendUnavailable when the robot does not answer)."""
        raise NotImplementedError

    def velocities(self, part: str) -> np.ndarray | None:
        """Joint velocities of ``part`` in degrees/second, or None when the backend does not report them."""
        return None

    def motion_done(self, part: str) -> bool:
        """True when every joint of ``part`` finished its position move."""
        raise NotImplementedError

    def ping(self) -> None:
        """Cheap liveness check; raises BackendUnavailable when the backend stops answering."""
        for p in self.parts():
            self.positions(p)

    def face_state(self) -> FaceState:
        """Last known face state."""
        return FaceState()

    # ------------------------------------------------------------------ motion
    def ensure_position_mode(self, part: str) -> None:
        """Check (and if needed set) position control on every joint of ``part``; ControlModeError otherwise."""

    def move(self, part: str, targets: np.ndarray, speeds: np.ndarray) -> None:
        """Position move of every joint of ``part``: reference speeds (deg/s) then targets (deg)."""
        raise NotImplementedError

    def stop(self, part: str) -> None:
        """Stop every joint of ``part`` now."""
        raise NotImplementedError

    def stop_parts(self, parts) -> dict:
        """Stop each of ``parts``; returns ``{part: reason}`` for those that could not be stopped (never raises)."""
        failed = {}
        for p in parts:
            try:
                self.stop(p)
            except Exception as e:  # noqa: BLE001 - keep stopping the other parts, report every failure
                failed[p] = str(getattr(e, "reason", e))
        return failed

    def stop_all(self) -> None:
        """Stop every part; tries all parts even when one fails, then raises the first error."""
        first = None
        for p in self.parts():
            try:
                self.stop(p)
            except Exception as e:  # noqa: BLE001 - keep stopping the other parts
                first = first or e
        if first is not None:
            raise first

    # ------------------------------------------------------------------ face and gaze
    def set_face(self, part: str, emotion: str) -> None:
        """Set one face part (``leb``, ``reb``, ``mou``, ``eli``, ``all``) to an emotion (``sur``, ``neu``, ...)."""
        raise UnsupportedCommand(f"{self.kind} backend has no face")

    def set_face_raw(self, code: str) -> None:
        """Send a raw face code (``S24`` eyelids, ``L08`` left eyebrow, ...)."""
        raise UnsupportedCommand(f"{self.kind} backend has no face")

    def look_at(self, point) -> None:
        """Fixate a 3-D point in the robot root frame (metres) with the gaze controller."""
        raise UnsupportedCommand(f"{self.kind} backend has no gaze controller")

    def has_external_blinker(self) -> bool:
        """True when an external blinker module owns the eyelids and must be paused around a scripted blink."""
        return False

    def pause_blinker(self) -> None:
        """Pause the external blinker module."""

    def resume_blinker(self) -> None:
        """Resume the external blinker module."""
