"""Clocks: wall time for the node, a simulated clock you advance by hand for tests and benchmarks."""

from __future__ import annotations

import threading
import time


class Clock:
    """Interface of a clock (seconds, monotonic)."""

    def now(self) -> float:
        """Current time in seconds."""
        raise NotImplementedError

    def sleep(self, dt: float) -> None:
        """Wait ``dt`` seconds of this clock's time."""
        raise NotImplementedError


class WallClock(Clock):
    """Monotonic wall clock (``time.monotonic``)."""

    def now(self) -> float:
        """Current monotonic time in seconds."""
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        """Sleep ``dt`` seconds of wall time (no-op for ``dt <= 0``)."""
        if dt > 0:
            time.sleep(dt)


class SimClock(Clock):
    """Simulated clock: time moves only through :meth:`advance` (or :meth:`sleep`).

    Parameters
    ----------
    start : float, optional (default: 0.0)
        Initial time in seconds.
    """

    def __init__(self, start: float = 0.0):
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        """Current simulated time in seconds."""
        with self._lock:
            return self._t

    def advance(self, dt: float) -> float:
        """Move the time forward by ``dt`` seconds (``dt >= 0``) and return the new time."""
        if dt < 0:
            raise ValueError(f"SimClock cannot go backwards (dt={dt})")
        with self._lock:
            self._t += dt
            return self._t

    def sleep(self, dt: float) -> None:
        """Advance the simulated time by ``dt`` (no real waiting)."""
        if dt > 0:
            self.advance(dt)
