"""In-process simulated iCub: head (6 joints), right arm (16) and face, moving at the commanded reference speeds.

Time comes from a :class:`~dmp_recognition.robot.clock.Clock`; with a :class:`SimClock` the motion is integrated
exactly up to the clock's current time on every query, so timing checks ("stopped within 100 ms") are real.
Motion model per joint: a position move runs at constant reference speed to its target; a stop decelerates at
``stop_deceleration`` (deg/s^2) to rest; the hardware limits act as mechanical stops (counted in
``limit_hits``; the safety layer must never let that happen).
"""

from __future__ import annotations

import re
import threading
from collections import deque

import numpy as np

from dmp_recognition.robot.backend import CommandLog, RobotBackend
from dmp_recognition.robot.clock import Clock, WallClock
from dmp_recognition.robot.errors import BackendError, BackendUnavailable
from dmp_recognition.robot.model import FACE_EMOTIONS, FACE_PARTS, FaceState, PartSpec

_IDLE, _MOVING, _STOPPING = 0, 1, 2
_RAW_RE = re.compile(r"^[LRMS][0-9A-Fa-f]{2}$")


class _Joints:
    """Kinematic state of one part (vectorised over its joints)."""

    def __init__(self, spec: PartSpec, home: np.ndarray):
        self.spec = spec
        self.pos = np.clip(np.asarray(home, dtype=float), spec.lower, spec.upper)
        self.vel = np.zeros(spec.n)
        self.target = self.pos.copy()
        self.ref_speed = np.full(spec.n, 10.0)
        self.mode = np.full(spec.n, _IDLE)
        self.limit_hits = 0

    def integrate(self, dt: float, decel: float) -> None:
        if dt <= 0:
            return
        mv = self.mode == _MOVING
        if np.any(mv):
            diff = self.target[mv] - self.pos[mv]
            step = self.ref_speed[mv] * dt
            arrive = np.abs(diff) <= step
            direction = np.sign(diff)
            newpos = np.where(arrive, self.target[mv], self.pos[mv] + direction * step)
            newvel = np.where(arrive, 0.0, direction * self.ref_speed[mv])
            self.pos[mv], self.vel[mv] = newpos, newvel
            m = self.mode[mv]
            m[arrive] = _IDLE
            self.mode[mv] = m
        st = self.mode == _STOPPING
        if np.any(st):
            v = self.vel[st]
            ts = np.abs(v) / decel
            done = dt >= ts
            s = np.sign(v)
            dp = np.where(done, v * ts / 2.0, v * dt - s * decel * dt * dt / 2.0)
            self.pos[st] = self.pos[st] + dp
            self.vel[st] = np.where(done, 0.0, v - s * decel * dt)
            m = self.mode[st]
            m[done] = _IDLE
            self.mode[st] = m
        out = (self.pos < self.spec.lower) | (self.pos > self.spec.upper)
        if np.any(out):
            self.limit_hits += int(np.count_nonzero(out))
            self.pos = np.clip(self.pos, self.spec.lower, self.spec.upper)
            self.vel[out] = 0.0
            self.mode[out] = _IDLE


class MockICub(RobotBackend):
    """Simulated iCub backend (the default of the demo and the tests).

    Parameters
    ----------
    specs : dict of str to PartSpec
        Parts to simulate; their limits act as the mechanical limits the mock reports (like ``get llim``).
    clock : Clock, optional (default: WallClock())
        Time base of the integration.
    home : dict of str to array, optional
        Start posture per part, degrees (default: zeros clipped into the limits).
    stop_deceleration : float, optional (default: 2000.0)
        Deceleration of a stop, degrees/second^2.
    eyelids_closed, eyelids_open : str, optional (default: "S24", "S48")
        Raw eyelid codes taken as closed / open (counts blinks).
    command_log : CommandLog, optional
        Log of the commands (one entry per call).
    """

    kind = "mock"
    is_real = False
    has_gaze_controller = False

    def __init__(
        self,
        specs: dict,
        clock: Clock | None = None,
        home: dict | None = None,
        stop_deceleration: float = 2000.0,
        eyelids_closed: str = "S24",
        eyelids_open: str = "S48",
        command_log: CommandLog | None = None,
    ):
        self.clock = clock or WallClock()
        super().__init__(specs, command_log or CommandLog(clock=self.clock.now))
        if stop_deceleration <= 0:
            raise ValueError("stop_deceleration must be > 0 (deg/s^2)")
        self.stop_deceleration = float(stop_deceleration)
        home = home or {}
        self._joints = {p: _Joints(s, home.get(p, np.zeros(s.n))) for p, s in self.specs.items()}
        self._lock = threading.RLock()
        self._t = self.clock.now()
        self._face = FaceState()
        self.eyelids_closed_code = eyelids_closed
        self.eyelids_open_code = eyelids_open
        self.face_history: deque = deque(maxlen=10000)  # (t, part, value), the latest only (runs all day)
        #: Fault injection: None, "reads" (state queries fail, commands work) or "unresponsive" (everything fails).
        self.fault: str | None = None

    # ------------------------------------------------------------------ internals
    def _update(self) -> None:
        now = self.clock.now()
        dt = now - self._t
        if dt > 0:
            for j in self._joints.values():
                j.integrate(dt, self.stop_deceleration)
            self._t = now

    def _check_fault(self, is_read: bool) -> None:
        if self.fault == "unresponsive" or (self.fault == "reads" and is_read):
            raise BackendUnavailable(f"mock iCub does not answer (fault injected: {self.fault})")

    def _part(self, part: str) -> _Joints:
        try:
            return self._joints[part]
        except KeyError:
            raise BackendError(f"mock iCub has no part {part!r} (parts: {', '.join(self._joints)})") from None

    # ------------------------------------------------------------------ state
    def hardware_limits(self, part: str) -> tuple:
        """(lower, upper) mechanical limits of ``part``, degrees."""
        s = self.spec(part)
        return s.lower.copy(), s.upper.copy()

    def positions(self, part: str) -> np.ndarray:
        """Simulated encoders of ``part`` at the clock's current time, degrees."""
        with self._lock:
            self._check_fault(True)
            self._update()
            return self._part(part).pos.copy()

    def velocities(self, part: str) -> np.ndarray:
        """Simulated joint velocities of ``part``, degrees/second."""
        with self._lock:
            self._check_fault(True)
            self._update()
            return self._part(part).vel.copy()

    def motion_done(self, part: str) -> bool:
        """True when no joint of ``part`` is moving or stopping."""
        with self._lock:
            self._check_fault(True)
            self._update()
            return bool(np.all(self._part(part).mode == _IDLE))

    def limit_hits(self, part: str) -> int:
        """How many times a joint of ``part`` ran into its mechanical limit."""
        with self._lock:
            return self._part(part).limit_hits

    def face_state(self) -> FaceState:
        """Current simulated face."""
        with self._lock:
            self._check_fault(True)
            return self._face.copy()

    def ping(self) -> None:
        """Raises BackendUnavailable while a fault is injected."""
        with self._lock:
            self._check_fault(True)

    # ------------------------------------------------------------------ motion
    def move(self, part: str, targets, speeds) -> None:
        """Start a position move: every joint runs at its reference speed (deg/s) to its target (deg)."""
        with self._lock:
            self._check_fault(False)
            self._update()
            j = self._part(part)
            t = np.asarray(targets, dtype=float).reshape(j.spec.n)
            v = np.abs(np.asarray(speeds, dtype=float).reshape(j.spec.n))
            self.command_log.add("sent", part, "move " + " ".join(f"{x:.3f}" for x in t))
            j.target = t.copy()
            j.ref_speed = v.copy()
            moving = (np.abs(t - j.pos) > 1e-9) & (v > 0)
            j.mode = np.where(moving, _MOVING, _IDLE)
            j.vel = np.where(moving, j.vel, 0.0)

    def stop(self, part: str) -> None:
        """Stop ``part``: every moving joint decelerates to rest."""
        with self._lock:
            self._check_fault(False)
            self._update()
            j = self._part(part)
            self.command_log.add("sent", part, "stop")
            j.mode = np.where(np.abs(j.vel) > 0, _STOPPING, _IDLE)
            j.target = j.pos.copy()

    # ------------------------------------------------------------------ face
    def set_face(self, part: str, emotion: str) -> None:
        """Set an emotion on a face part (``leb``/``reb``/``mou``/``eli``/``all``)."""
        with self._lock:
            self._check_fault(False)
            if part not in FACE_PARTS or emotion not in FACE_EMOTIONS:
                raise BackendError(f"mock face: unknown part/emotion {part!r} {emotion!r}")
            self.command_log.add("sent", "face", f"set {part} {emotion}")
            parts = ("leb", "reb", "mou", "eli") if part == "all" else (part,)
            for p in parts:
                attr = {"leb": "left_eyebrow", "reb": "right_eyebrow", "mou": "mouth", "eli": "eyelids"}[p]
                setattr(self._face, attr, emotion)
                self.face_history.append((self.clock.now(), p, emotion))

    def set_face_raw(self, code: str) -> None:
        """Apply a raw face code: ``L``/``R`` eyebrows, ``M`` mouth, ``S`` eyelids, then two hex digits."""
        with self._lock:
            self._check_fault(False)
            if not isinstance(code, str) or not _RAW_RE.match(code):
                raise BackendError(f"mock face: invalid raw code {code!r} (expected e.g. S24, L08)")
            self.command_log.add("sent", "face", f"raw {code}")
            attr = {"L": "left_eyebrow", "R": "right_eyebrow", "M": "mouth", "S": "eyelids"}[code[0]]
            setattr(self._face, attr, code)
            if code[0] == "S":
                if code == self.eyelids_closed_code:
                    self._face.eyelids_open = False
                elif code == self.eyelids_open_code:
                    if not self._face.eyelids_open:
                        self._face.blinks += 1
                    self._face.eyelids_open = True
            self.face_history.append((self.clock.now(), code[0], code))
