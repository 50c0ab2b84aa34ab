"""One rate meter for the package: count events, their rate over a sliding window, seconds since the last one.

Core module (standard library only). The clock is injectable so tests drive time by hand::

    meter = RateMeter(window_s=1.0)
    meter.tick()          # one event now
    meter.tick(5)         # five events now
    meter.rate()          # events per second over the last window_s seconds
    meter.seconds_since_last()
    meter.tick(now=t); meter.rate(now=t)   # explicit timestamps (s on the same clock), e.g. one per snapshot
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable


class RateMeter:
    """Events counted over a sliding window.

    Parameters
    ----------
    window_s : float, optional (default: 1)
        Length of the window of :meth:`rate`, seconds (> 0).
    clock : callable, optional (default: time.monotonic)
        Returns the current time in seconds.
    """

    def __init__(self, window_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        if not window_s > 0 or not math.isfinite(window_s):
            raise ValueError(f"window_s must be a finite number > 0, got {window_s!r}")
        self.window_s = float(window_s)
        self._clock = clock
        self._created = clock()
        self._events: deque = deque()  # (time s, count), oldest first
        self._in_window = 0
        self.count = 0
        self.last_time: float | None = None

    def tick(self, n: int = 1, now: float | None = None) -> None:
        """Count ``n`` events (>= 0) happening now (or at ``now``, s on the meter's clock, not before the previous
        event); ``n == 0`` counts nothing."""
        if n <= 0:
            return
        now = self._clock() if now is None else float(now)
        self._events.append((now, n))
        self._in_window += n
        self.count += n
        self.last_time = now
        self._trim(now)

    def _trim(self, now: float) -> None:
        edge = now - self.window_s
        ev = self._events
        while ev and ev[0][0] <= edge:
            self._in_window -= ev.popleft()[1]

    def rate(self, now: float | None = None) -> float:
        """Events per second over the last ``window_s`` seconds (over the meter's age while it is younger);
        ``now``: the time to measure at (s on the meter's clock; default: the clock's current time)."""
        now = self._clock() if now is None else float(now)
        self._trim(now)
        span = min(self.window_s, now - self._created)
        return self._in_window / span if span > 0 else 0.0

    def seconds_since_last(self, now: float | None = None) -> float | None:
        """Seconds since the last event (until ``now``, default the clock's current time), None before the first."""
        if self.last_time is None:
            return None
        return (self._clock() if now is None else float(now)) - self.last_time

    def reset(self, now: float | None = None) -> None:
        """Forget every event (the meter's age starts again, now or at ``now``, s on the meter's clock)."""
        self._created = self._clock() if now is None else float(now)
        self._events.clear()
        self._in_window = 0
        self.count = 0
        self.last_time = None
