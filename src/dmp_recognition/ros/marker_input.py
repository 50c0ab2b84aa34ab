"""Marker-frame input of the recognizer node: LCM (the VZ4000 driver) or a ROS topic (``rosbag play``).

Both inputs have the interface of :class:`~.bridge_lcm.LcmReceiver`: they put :class:`~.bridge_lcm.Received`
items (channel, encoded ``marker_frame_t`` bytes, wall and monotonic receive times) into the node's
:class:`~.bridge_lcm.FrameQueue`, and offer ``start()``, ``stop()``, ``alive``, ``error`` and ``received``. The
node therefore processes a frame from a bag exactly as the same frame from LCM: :func:`msg_to_frame` restores
every field the recognizer reads (driver host time from ``header.stamp``, device time, sequence, frame id, ids,
names, positions, visibility and status), so ``rosbag record`` of ``~marker_frames`` (published with
``output/stamp_source: host``) played back into a recognizer reproduces its decisions.

Select the input with ``~input/source`` (``lcm`` | ``ros``); the ROS topic is ``~input/topic``, a name relative
to the node's namespace (default ``marker_frames``) to be set with ``<remap from="marker_frames" to="..."/>``.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from dmp_recognition.mocap.processing import MarkerFrame
from dmp_recognition.ros.bridge_lcm import FrameQueue, LcmReceiver, Received

SOURCES = ("lcm", "ros")
DEFAULT_TOPIC = "marker_frames"
STATUS_VISIBLE, STATUS_OCCLUDED = 0, 1  # dmp_recognition_lcm.marker_frame_t.STATUS_*
LOG_THROTTLE_S = 5.0  # at most one log line per this many seconds about malformed messages


class MarkerMessageError(ValueError):
    """A ``dmp_recognition/MarkerFrame`` message whose per-marker arrays disagree in length."""


def msg_to_frame(msg) -> MarkerFrame:
    """:class:`MarkerFrame` of a ``dmp_recognition/MarkerFrame`` message (positions in metres).

    ``utime`` is ``header.stamp`` in microseconds; positions of invisible markers are NaN; a message without
    ``status`` (older recordings) gets VISIBLE / OCCLUDED from ``visible``. Raises :class:`MarkerMessageError`
    when the per-marker arrays differ in length.
    """
    n = len(msg.names)
    status = list(getattr(msg, "status", []) or [])
    lengths = {
        "tcm_ids": len(msg.tcm_ids),
        "led_ids": len(msg.led_ids),
        "positions": len(msg.positions),
        "visible": len(msg.visible),
    }
    if status:
        lengths["status"] = len(status)
    bad = {k: v for k, v in lengths.items() if v != n}
    if bad:
        raise MarkerMessageError(
            f"MarkerFrame seq {msg.sequence}: {n} names but " + ", ".join(f"{v} {k}" for k, v in bad.items())
        )
    visible = np.asarray(msg.visible, dtype=bool).reshape(n)
    pos = np.array([[p.x, p.y, p.z] for p in msg.positions], dtype=float).reshape(n, 3)
    pos[~visible] = math.nan
    if not status:
        status = [STATUS_VISIBLE if v else STATUS_OCCLUDED for v in visible]
    return MarkerFrame(
        utime=int(msg.header.stamp.to_nsec() // 1000),
        device_time=float(msg.device_time),
        sequence=int(msg.sequence),
        frame_id=str(msg.header.frame_id),
        tcm_id=np.asarray(msg.tcm_ids, dtype=np.int32).reshape(n),
        led_id=np.asarray(msg.led_ids, dtype=np.int32).reshape(n),
        names=list(msg.names),
        position=pos,
        visible=visible,
        status=np.asarray(status, dtype=np.int8).reshape(n),
    )


def frame_to_msg(frame: MarkerFrame, stamp_us: int | None = None, frame_id: str | None = None):
    """``dmp_recognition/MarkerFrame`` of a frame: stamp ``stamp_us`` (default the driver host time ``utime``,
    microseconds), ``frame_id`` (default the frame's), positions in metres."""
    from dmp_recognition.ros.recognizer_messages import frame_msg

    us = int(frame.utime if stamp_us is None else stamp_us)
    return frame_msg(frame, us, frame.frame_id if frame_id is None else frame_id)


def encode_frame(frame: MarkerFrame) -> bytes:
    """Encoded ``marker_frame_t`` bytes of a frame (what the driver publishes on LCM)."""
    from dmp_recognition.mocap.lcm_io import to_lcm

    return to_lcm(frame).encode()


class RosMarkerInput:
    """Subscribe to ``dmp_recognition/MarkerFrame`` on ``topic`` and queue the frames as LCM would.

    Parameters
    ----------
    topic : str
        Topic name, resolved by rospy (relative names in the node's namespace, remappable).
    channel : str
        Channel name given to the queued items (the node's ``input/channel``: the items are frames).
    queue : FrameQueue
    queue_size : int
        rospy's subscriber queue (messages), as large as the node's frame queue so that a bag played at speed
        loses nothing.
    """

    def __init__(self, topic: str, channel: str, queue: FrameQueue, queue_size: int = 1000) -> None:
        self.topic = topic
        self.channel = channel
        self.queue = queue
        self.queue_size = int(queue_size)
        self.received = {channel: 0}
        self.invalid = 0
        self.last_invalid = ""
        self.error: BaseException | None = None
        self._sub = None
        self._lock = threading.Lock()
        self._last_log = -math.inf

    def _on_msg(self, msg) -> None:
        wall, mono = time.time(), time.monotonic()
        try:
            data = encode_frame(msg_to_frame(msg))
        except (MarkerMessageError, ValueError, TypeError) as exc:
            with self._lock:
                self.invalid += 1
                self.last_invalid = str(exc)
                log = mono - self._last_log >= LOG_THROTTLE_S
                if log:
                    self._last_log = mono
            if log:
                import rospy

                rospy.logerr(
                    f"recognizer: dropped {self.invalid} malformed MarkerFrame message(s) on {self.topic}: {exc}"
                )
            return
        with self._lock:
            self.received[self.channel] += 1
        self.queue.put(Received(self.channel, data, wall, mono))

    def start(self) -> RosMarkerInput:
        """Subscribe; returns self."""
        import rospy

        from dmp_recognition.msg import MarkerFrame as MarkerFrameMsg

        sub = rospy.Subscriber(self.topic, MarkerFrameMsg, self._on_msg, queue_size=self.queue_size, tcp_nodelay=True)
        self._sub = sub
        self.topic = sub.resolved_name
        return self

    @property
    def alive(self) -> bool:
        """True while subscribed."""
        return self._sub is not None

    @property
    def description(self) -> str:
        """Where the frames come from, for the start-up log line."""
        return f"ROS topic {self.topic}"

    def stop(self, timeout_s: float = 1.0) -> None:
        """Unsubscribe (``timeout_s`` unused: rospy's threads are not ours)."""
        if self._sub is not None:
            self._sub.unregister()
            self._sub = None


def open_input(params, channels, queue: FrameQueue):
    """The node's input of ``params.input.source``: :class:`LcmReceiver` on ``channels`` or
    :class:`RosMarkerInput` on ``params.input.topic`` (frames only; no driver status on ROS)."""
    ip = params.input
    source = getattr(ip, "source", "lcm")
    if source == "ros":
        return RosMarkerInput(
            getattr(ip, "topic", DEFAULT_TOPIC) or DEFAULT_TOPIC, ip.channel, queue, queue_size=ip.queue_size
        )
    if source != "lcm":
        raise ValueError(f"~input/source must be one of {', '.join(SOURCES)}, got {source!r}")
    return LcmReceiver(ip.lcm_url, channels, queue)
