"""LCM side of the motion-capture package: opening a URL with a clear error, converting
:class:`~dmp_recognition.mocap.processing.MarkerFrame` to and from ``dmp_recognition_lcm.marker_frame_t``,
and a small threaded subscriber used by tests, benchmarks and the demo.
"""

from __future__ import annotations

import select
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from dmp_recognition.mocap.errors import MULTICAST_ROUTE_FIX, LcmOpenError
from dmp_recognition.mocap.processing import MarkerFrame
from dmp_recognition_lcm import marker_frame_t


def open_lcm(url: str | None = None):
    """``lcm.LCM(url)`` (None: LCM's default URL, ``$LCM_DEFAULT_URL`` or the built-in multicast group).

    Raises
    ------
    LcmOpenError
        With a message naming the URL and, for UDP multicast, the route fix
        ``ip route add 224.0.0.0/4 dev lo`` (the usual cause on a machine without a multicast route).
    """
    import os

    import lcm

    try:
        return lcm.LCM(url) if url else lcm.LCM()
    except (RuntimeError, OSError, ValueError) as exc:
        shown = url or os.environ.get("LCM_DEFAULT_URL") or "LCM's default udpm://239.255.76.67:7667"
        msg = f"LCM cannot open {shown!r} ({exc})."
        if shown.startswith("udpm") or not url:
            msg += (
                f" If this machine has no multicast route (offline or loopback only), add one with "
                f"'{MULTICAST_ROUTE_FIX}'; use ttl=0 to keep the traffic on this host, or choose another "
                f"URL (--lcm-url, e.g. memq:// inside one process or file:///path/log.lcm?mode=w)."
            )
        else:
            msg += " Check the provider and its options (udpm://GROUP:PORT?ttl=0, memq://, file://PATH?mode=w)."
        raise LcmOpenError(msg) from exc


def lcm_publish_error(url: str | None, exc: Exception) -> str:
    """One-line message for a failed ``publish`` on ``url`` (names the multicast route fix for udpm://)."""
    msg = f"LCM publish failed ({exc})"
    if not url or url.startswith("udpm"):
        msg += f"; if the multicast route is gone, add it again: '{MULTICAST_ROUTE_FIX}'"
    return msg


def to_lcm(frame: MarkerFrame) -> marker_frame_t:
    """``marker_frame_t`` message of a processed frame."""
    msg = marker_frame_t()
    msg.utime = int(frame.utime)
    msg.device_time = float(frame.device_time)
    msg.sequence = int(frame.sequence)
    msg.frame_id = frame.frame_id
    msg.num_markers = frame.n_markers
    msg.tcm_id = frame.tcm_id.tolist()
    msg.led_id = frame.led_id.tolist()
    msg.name = list(frame.names)
    msg.position = frame.position.tolist()
    msg.visible = frame.visible.tolist()
    msg.status = frame.status.tolist()
    return msg


def decode_marker_frame(data: bytes) -> MarkerFrame:
    """:class:`MarkerFrame` from encoded ``marker_frame_t`` bytes (raises ValueError on another type)."""
    msg = marker_frame_t.decode(data)
    n = msg.num_markers
    return MarkerFrame(
        utime=msg.utime,
        device_time=msg.device_time,
        sequence=msg.sequence,
        frame_id=msg.frame_id,
        tcm_id=np.asarray(msg.tcm_id, dtype=np.int32),
        led_id=np.asarray(msg.led_id, dtype=np.int32),
        names=list(msg.name),
        position=np.asarray(msg.position, dtype=float).reshape(n, 3),
        visible=np.asarray(msg.visible, dtype=bool),
        status=np.asarray(msg.status, dtype=np.int8),
    )


class LcmCollector:
    """Subscribe to channels in a background thread and keep the decoded messages (bounded).

    Parameters
    ----------
    url : str or None
        LCM URL (tests: ``udpm://239.255.76.67:<unique port>?ttl=0``; None: LCM's default).
    channels : dict of str to callable
        Channel -> decoder (e.g. ``decode_marker_frame``, ``driver_status_t.decode``).
    maxlen : int, optional (default: 100000)
        Messages kept per channel.
    on_message : callable, optional
        ``on_message(channel, decoded, receive_time_s)`` called in the LCM thread.
    queue_capacity : int, optional (default: 10000)
        Messages LCM queues per subscription before it drops (LCM's own default, 30, loses messages at 1 kHz
        as soon as this thread is held up for 30 ms).
    """

    def __init__(
        self,
        url: str | None,
        channels: dict,
        maxlen: int = 100_000,
        on_message: Callable | None = None,
        queue_capacity: int = 10_000,
    ) -> None:
        self.lc = open_lcm(url)
        self.messages: dict[str, deque[Any]] = {ch: deque(maxlen=maxlen) for ch in channels}
        self.receive_times: dict[str, deque[float]] = {ch: deque(maxlen=maxlen) for ch in channels}
        self._decoders = dict(channels)
        self._on_message = on_message
        self._cond = threading.Condition()
        self._stop = threading.Event()
        for ch in channels:
            sub = self.lc.subscribe(ch, self._handler)
            sub.set_queue_capacity(queue_capacity)
        self._thread = threading.Thread(target=self._run, name="lcm-collector", daemon=True)

    def _handler(self, channel: str, data: bytes) -> None:
        t = time.time()
        msg = self._decoders[channel](data)
        with self._cond:
            self.messages[channel].append(msg)
            self.receive_times[channel].append(t)
            self._cond.notify_all()
        if self._on_message is not None:
            self._on_message(channel, msg, t)

    def _run(self) -> None:
        fd = self.lc.fileno()
        while not self._stop.is_set():
            r, _, _ = select.select([fd], [], [], 0.05)
            if r:
                self.lc.handle()

    def start(self) -> LcmCollector:
        """Start the receive thread; returns self."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the receive thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> LcmCollector:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait_for(self, channel: str, count: int = 1, timeout_s: float = 5.0, predicate: Callable | None = None) -> bool:
        """Wait until ``count`` messages on ``channel`` (satisfying ``predicate`` if given) have arrived."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                msgs = self.messages[channel]
                n = len(msgs) if predicate is None else sum(1 for m in msgs if predicate(m))
                if n >= count:
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)

    def get(self, channel: str) -> list:
        """Copy of the messages received on ``channel``."""
        with self._cond:
            return list(self.messages[channel])
