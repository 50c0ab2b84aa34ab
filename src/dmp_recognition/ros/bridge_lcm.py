"""LCM side of the recognizer node: a receive thread that only timestamps raw messages and queues them.

Decoding and recognition happen in the consumer's thread, so the LCM socket is drained at once whatever the
recognizer costs (a rollout at motion onset takes milliseconds), and a burst is absorbed by the bounded
:class:`FrameQueue` (oldest dropped and counted when full) instead of the kernel's socket buffer.
No rospy here.
"""

from __future__ import annotations

import select
import threading
import time
from collections import deque
from dataclasses import dataclass

from dmp_recognition.mocap.lcm_io import open_lcm

SELECT_TIMEOUT_S = 0.05  # longest wait of the receive loop, bounds the stop latency


@dataclass
class Received:
    """One raw LCM message: channel, bytes, wall-clock (s since the epoch) and monotonic receive times."""

    channel: str
    data: bytes
    wall: float
    mono: float


class FrameQueue:
    """Bounded FIFO between threads; :meth:`put` never blocks (drops the oldest when full).

    Parameters
    ----------
    maxlen : int
        Capacity, messages.
    """

    def __init__(self, maxlen: int) -> None:
        if maxlen < 1:
            raise ValueError("queue capacity must be >= 1")
        self._q: deque = deque()
        self.maxlen = int(maxlen)
        self._cond = threading.Condition()
        self.overflows = 0
        self.high_water = 0

    def put(self, item) -> None:
        """Append ``item``; when full the oldest item is dropped (counted in :attr:`overflows`)."""
        with self._cond:
            if len(self._q) >= self.maxlen:
                self._q.popleft()
                self.overflows += 1
            self._q.append(item)
            self.high_water = max(self.high_water, len(self._q))
            self._cond.notify()

    def get(self, timeout: float | None = None):
        """Oldest item, waiting up to ``timeout`` s; None on timeout."""
        with self._cond:
            if not self._q:
                self._cond.wait(timeout)
                if not self._q:
                    return None
            return self._q.popleft()

    def __len__(self) -> int:
        with self._cond:
            return len(self._q)


LCM_QUEUE_CAPACITY = 10000  # messages LCM itself buffers per subscription before the handler runs


class LcmReceiver:
    """Subscribe to LCM channels in a background thread and queue :class:`Received` messages.

    Parameters
    ----------
    url : str
        LCM URL ("" or None: LCM's default, i.e. ``$LCM_DEFAULT_URL`` or its built-in multicast group).
    channels : sequence of str
        Exact channel names (regex characters are escaped).
    queue : FrameQueue

    Raises
    ------
    dmp_recognition.mocap.errors.LcmOpenError
        LCM cannot open the URL (message names the URL and the multicast-route fix).
    """

    def __init__(self, url: str | None, channels, queue: FrameQueue) -> None:
        import re

        self.url = url or None
        self.lc = open_lcm(self.url)
        self.queue = queue
        self.received = {ch: 0 for ch in channels}
        self._subs = [self.lc.subscribe(f"^{re.escape(ch)}$", self._handler) for ch in channels]
        for sub in self._subs:  # LCM's default of 30 queued messages per subscription drops bursts
            sub.set_queue_capacity(LCM_QUEUE_CAPACITY)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recognizer-lcm", daemon=True)
        self.error: BaseException | None = None

    def _handler(self, channel: str, data: bytes) -> None:
        self.received[channel] = self.received.get(channel, 0) + 1
        self.queue.put(Received(channel, data, time.time(), time.monotonic()))

    def _run(self) -> None:
        fd = self.lc.fileno()
        try:
            while not self._stop.is_set():
                r, _, _ = select.select([fd], [], [], SELECT_TIMEOUT_S)
                if r:
                    self.lc.handle()
        except Exception as exc:  # noqa: BLE001 - reported through .error and the diagnostics
            self.error = exc

    def start(self) -> LcmReceiver:
        """Start the receive thread; returns self."""
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        """True while the receive thread runs."""
        return self._thread.is_alive()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the receive thread and unsubscribe."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)
        for s in self._subs:
            try:
                self.lc.unsubscribe(s)
            except Exception:  # noqa: BLE001 - closing anyway
                pass
