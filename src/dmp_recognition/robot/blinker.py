"""Autonomous blinker (like iCubBlinker): blinks at random intervals while it owns the eyelids.

It is registered as the *pausable* owner of the eyelids: a scripted blink claims the eyelids, which pauses the
blinker, and releasing them resumes it (one owner per actuator).
"""

from __future__ import annotations

import random


class Blinker:
    """Periodic blinks through a face command function.

    Parameters
    ----------
    send_raw : callable
        ``send_raw(code)`` sends a raw eyelid code (guarded by the controller).
    closed, opened : str
        Raw codes of closed and open eyelids.
    closed_time : float
        Seconds the eyelids stay closed.
    min_interval, max_interval : float
        Range of the random time between blinks, seconds.
    seed : int, optional
        Random seed (reproducible intervals).
    """

    owner = "blinker"

    def __init__(
        self,
        send_raw,
        closed: str,
        opened: str,
        closed_time: float,
        min_interval: float,
        max_interval: float,
        seed: int | None = None,
    ):
        if not 0 < min_interval <= max_interval:
            raise ValueError("blinker: need 0 < min_interval <= max_interval (seconds)")
        self.send_raw = send_raw
        self.closed, self.opened, self.closed_time = closed, opened, float(closed_time)
        self.min_interval, self.max_interval = float(min_interval), float(max_interval)
        self._rng = random.Random(seed)
        self.paused = False
        self._next: float | None = None
        self._open_at: float | None = None
        self.blinks = 0

    def pause(self) -> None:
        """Stop blinking (an open still pending is left to the new owner)."""
        self.paused = True
        self._open_at = None

    def resume(self) -> None:
        """Blink again; the next blink comes after a fresh random interval."""
        self.paused = False
        self._next = None

    def tick(self, now: float) -> None:
        """Send the blink commands that are due at ``now`` (errors propagate to the caller)."""
        if self.paused:
            return
        if self._open_at is not None:
            if now >= self._open_at:
                self._open_at = None
                self.send_raw(self.opened)
                self.blinks += 1
            return
        if self._next is None:
            self._next = now + self._rng.uniform(self.min_interval, self.max_interval)
        elif now >= self._next:
            self._next = None
            self.send_raw(self.closed)
            self._open_at = now + self.closed_time
