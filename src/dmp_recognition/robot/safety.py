"""Safety: position limits intersected with an envelope, speed limits, latched e-stop, arming, watchdog and
actuator ownership. Pure Python; the controller consults these before anything reaches a backend.

Units: degrees and degrees/second, seconds.
"""

from __future__ import annotations

import threading

import numpy as np

from dmp_recognition.robot.errors import ActuatorBusy, LimitViolation, RobotConfigError
from dmp_recognition.robot.model import PartSpec


class SafetyLimits:
    """Allowed joint ranges and speeds per part.

    The allowed range of a joint is the robot's limits (read from the robot, else configured), shrunk by
    ``margin_deg``, intersected with the configured envelope.

    Parameters
    ----------
    specs : dict of str to PartSpec
        Configured joints and limits (degrees) and speed limits (degrees/second) per part.
    envelope : dict, optional
        ``{part: {joint: [lo, hi]}}`` degrees; joints not listed are limited by the robot limits only.
    hardware : dict, optional
        ``{part: (lower array, upper array)}`` limits read from the robot, degrees; replaces the configured ones.
    margin_deg : float, optional (default: 0.0)
        Distance kept from the robot limits, degrees.
    """

    def __init__(
        self, specs: dict, envelope: dict | None = None, hardware: dict | None = None, margin_deg: float = 0.0
    ):
        self.specs = specs
        self.margin_deg = float(margin_deg)
        self._lower: dict = {}
        self._upper: dict = {}
        self._speed: dict = {}
        self.source: dict = {}
        envelope = envelope or {}
        hardware = hardware or {}
        for name in envelope:
            if name not in specs:
                raise RobotConfigError(f"safety.envelope: unknown part {name!r} (parts: {', '.join(specs)})")
        for part, spec in specs.items():
            if part in hardware and hardware[part] is not None:
                lo, hi = (np.asarray(a, dtype=float).reshape(spec.n) for a in hardware[part])
                self.source[part] = "robot"
            else:
                lo, hi = spec.lower.copy(), spec.upper.copy()
                self.source[part] = "config"
            lo = lo + self.margin_deg
            hi = hi - self.margin_deg
            for joint, rng in (envelope.get(part) or {}).items():
                try:
                    i = spec.index(joint)
                except KeyError as e:
                    raise RobotConfigError(f"safety.envelope.{part}: {e.args[0]}") from None
                try:
                    elo, ehi = float(rng[0]), float(rng[1])
                except (TypeError, ValueError, IndexError):
                    raise RobotConfigError(f"safety.envelope.{part}.{joint}: expected [lo, hi] degrees") from None
                lo[i], hi[i] = max(lo[i], elo), min(hi[i], ehi)
            bad = np.nonzero(lo > hi)[0]
            if bad.size:
                j = spec.joints[bad[0]]
                raise RobotConfigError(
                    f"safety: empty allowed range for {part}.{j} "
                    f"(robot limits and envelope do not overlap: [{lo[bad[0]]}, {hi[bad[0]]}])"
                )
            self._lower[part], self._upper[part] = lo, hi
            self._speed[part] = spec.max_speed.copy()

    def lower(self, part: str) -> np.ndarray:
        """Lowest allowed position per joint of ``part``, degrees."""
        return self._lower[part].copy()

    def upper(self, part: str) -> np.ndarray:
        """Highest allowed position per joint of ``part``, degrees."""
        return self._upper[part].copy()

    def max_speed(self, part: str) -> np.ndarray:
        """Largest allowed reference speed per joint of ``part``, degrees/second."""
        return self._speed[part].copy()

    def check(self, part: str, targets, speeds=None) -> None:
        """Raise LimitViolation (with the joint, value and bound) unless every target and speed is allowed.

        Parameters
        ----------
        part : str
        targets : array-like, shape (n,)
            Joint targets, degrees.
        speeds : array-like, shape (n,), optional
            Reference speeds, degrees/second (absolute values are checked).
        """
        if part not in self._lower:
            raise LimitViolation(f"unknown part {part!r}", part)
        spec: PartSpec = self.specs[part]
        t = np.asarray(targets, dtype=float)
        if t.shape != (spec.n,):
            raise LimitViolation(f"{part}: expected {spec.n} targets, got shape {t.shape}", part)
        if not np.all(np.isfinite(t)):
            j = spec.joints[int(np.nonzero(~np.isfinite(t))[0][0])]
            raise LimitViolation(f"{part}.{j}: target is not a finite number", part)
        lo, hi = self._lower[part], self._upper[part]
        tol = 1e-9
        for i in np.nonzero((t < lo - tol) | (t > hi + tol))[0]:
            raise LimitViolation(
                f"{part}.{spec.joints[i]}: target {t[i]:.2f} deg outside allowed "
                f"[{lo[i]:.2f}, {hi[i]:.2f}] deg ({self.source[part]} limits and envelope)",
                part,
            )
        if speeds is not None:
            v = np.abs(np.asarray(speeds, dtype=float))
            if v.shape != (spec.n,) or not np.all(np.isfinite(v)):
                raise LimitViolation(f"{part}: reference speeds must be {spec.n} finite numbers", part)
            vmax = self._speed[part]
            for i in np.nonzero(v > vmax + tol)[0]:
                raise LimitViolation(
                    f"{part}.{spec.joints[i]}: speed {v[i]:.2f} deg/s above limit {vmax[i]:.2f} deg/s", part
                )


class EStop:
    """Latched emergency stop: once triggered it stays active until :meth:`reset`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.active = False
        self.reason = ""
        self.count = 0
        self.delivered = True  # the last e-stop's stop reached every part
        self.undelivered: dict = {}  # part -> why the stop could not be delivered (last e-stop)

    def trigger(self, reason: str) -> bool:
        """Latch the stop with ``reason``; returns True when it was not active before."""
        with self._lock:
            first = not self.active
            if first:
                self.active, self.reason = True, reason
                self.count += 1
            return first

    def reset(self) -> bool:
        """Clear the latch; returns True when it was active."""
        with self._lock:
            was = self.active
            self.active, self.reason = False, ""
            self.delivered, self.undelivered = True, {}
            return was


class Watchdog:
    """Trips when the backend has not answered for ``timeout`` seconds.

    Parameters
    ----------
    timeout : float
        Seconds without a successful backend answer before :meth:`expired` is True.
    now : float
        Start time, seconds (the watchdog starts fed).
    """

    def __init__(self, timeout: float, now: float):
        if timeout <= 0:
            raise RobotConfigError("watchdog.timeout must be > 0 seconds")
        self.timeout = float(timeout)
        self.last_ok = float(now)
        self.last_error = ""

    def feed(self, now: float) -> None:
        """Record a successful answer at ``now``."""
        self.last_ok = float(now)
        self.last_error = ""

    def silent_for(self, now: float) -> float:
        """Seconds since the last successful answer."""
        return float(now) - self.last_ok

    def expired(self, now: float) -> bool:
        """True when no answer came for more than ``timeout`` seconds."""
        return self.silent_for(now) > self.timeout


class ActuatorOwnership:
    """One owner per actuator (``head``, ``right_arm``, ``eyelids``, ``eyebrows``, ``mouth``).

    A *pausable* owner (a blinker) is paused when another owner claims its actuator and resumed on release.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._owner: dict = {}
        self._pausable: dict = {}  # actuator -> (owner, pause_fn, resume_fn)
        self._paused: dict = {}  # actuator -> (owner, resume_fn) of a paused pausable owner

    def register_pausable(self, actuator: str, owner: str, pause, resume) -> None:
        """Make ``owner`` the default, pausable owner of ``actuator`` (pause()/resume() called around claims)."""
        with self._lock:
            self._pausable[actuator] = (owner, pause, resume)
            self._owner.setdefault(actuator, owner)

    def owner(self, actuator: str) -> str | None:
        """Current owner of ``actuator`` (None when free)."""
        with self._lock:
            return self._owner.get(actuator)

    def claim(self, actuator: str, owner: str) -> None:
        """Take ``actuator`` for ``owner``; pauses a pausable owner, raises ActuatorBusy for any other owner."""
        with self._lock:
            cur = self._owner.get(actuator)
            if cur in (None, owner):
                self._owner[actuator] = owner
                return
            p = self._pausable.get(actuator)
            if p is not None and p[0] == cur:
                p[1]()
                self._paused[actuator] = (cur, p[2])
                self._owner[actuator] = owner
                return
            raise ActuatorBusy(f"{actuator} is owned by {cur} (requested by {owner})", actuator)

    def release(self, actuator: str, owner: str) -> None:
        """Give ``actuator`` back; a paused owner gets it back and is resumed."""
        with self._lock:
            if self._owner.get(actuator) != owner:
                return
            paused = self._paused.pop(actuator, None)
            if paused is not None:
                self._owner[actuator] = paused[0]
                paused[1]()
            else:
                self._owner.pop(actuator, None)

    def check(self, actuator: str, owner: str) -> None:
        """Raise ActuatorBusy unless ``actuator`` is free or owned by ``owner``."""
        with self._lock:
            cur = self._owner.get(actuator)
            if cur not in (None, owner):
                raise ActuatorBusy(f"{actuator} is owned by {cur} (command from {owner} refused)", actuator)

    def snapshot(self) -> dict:
        """Copy of the actuator -> owner table."""
        with self._lock:
            return dict(self._owner)
