"""ROS messages of the recognizer node from :class:`~dmp_recognition.ros.recognizer_pipeline.FrameOutput`.

Pure conversions (message classes only, no publisher, no master): tested without roscore.

- ``dmp_recognition/RecognitionSignals`` at every processed frame (IDLE frames carry no hypotheses);
- ``dmp_recognition/Decision`` once per episode;
- ``dmp_recognition/MarkerFrame``: the bridged LCM frame;
- ``geometry_msgs/TransformStamped``: TF of the wrist and of every object with a known position;
- ``visualization_msgs/MarkerArray`` for rviz: observed wrist path (white), each hypothesis' simulated path
  coloured by its signal (relative to the highest: blue = low, red = high; the decided one thicker), object
  spheres (green once decided on) and text labels.
"""

from __future__ import annotations

import math

import numpy as np
import rospy
from geometry_msgs.msg import Point, TransformStamped
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dmp_recognition.msg import Decision as DecisionMsg
from dmp_recognition.msg import MarkerFrame as MarkerFrameMsg
from dmp_recognition.msg import RecognitionSignals
from dmp_recognition.recognition.episodes import DECIDED, IDLE, OBSERVING
from dmp_recognition.ros.params import RecognizerParams
from dmp_recognition.ros.recognizer_pipeline import FrameOutput

PHASE_CODES = {
    IDLE: RecognitionSignals.IDLE,
    OBSERVING: RecognitionSignals.OBSERVING,
    DECIDED: RecognitionSignals.DECIDED,
}
US_PER_S = 1_000_000
MAX_STAMP_US = (2**32 - 1) * US_PER_S
MAX_ID = 2**16 - 1  # MarkerFrame tcm_ids / led_ids are uint16
OBSERVED_COLOUR = (1.0, 1.0, 1.0, 0.9)
OBJECT_COLOUR = (0.6, 0.6, 0.6, 0.8)
DECIDED_OBJECT_COLOUR = (0.1, 0.9, 0.2, 0.9)
TEXT_HEIGHT_FACTOR = 0.6  # text height = object_scale * factor
DECIDED_WIDTH_FACTOR = 3.0  # line width of the decided hypothesis = line_width * factor
LABEL_LIFT_FACTOR = 4.0  # hypothesis labels float line_width * factor above their path's end
LABEL_SIZE_FACTOR = 0.5  # hypothesis label height relative to an object label


def stamp(us: int) -> rospy.Time:
    """rospy.Time of a time in microseconds since the epoch (exact, no float rounding), clamped to what a ROS time
    can hold (0 to 2^32 - 1 s), so that no stamp makes a message unserialisable."""
    us = min(max(int(us), 0), MAX_STAMP_US)
    return rospy.Time(us // US_PER_S, (us % US_PER_S) * 1000)


def signals_msg(out: FrameOutput, mode: str) -> RecognitionSignals:
    """RecognitionSignals of a processed frame (phase idle: no hypotheses, elapsed 0; the frame that ends a
    rejected episode: state REJECTED with that episode's last hypotheses)."""
    m = RecognitionSignals()
    m.header.stamp = stamp(out.stamp_us)
    m.header.frame_id = out.world_frame
    m.episode = int(out.episode)
    m.state = PHASE_CODES[out.phase]
    if (out.state is not None and getattr(out.state, "rejected", False)) or out.ended_rejected:
        m.state = RecognitionSignals.REJECTED  # "no known action": no decision follows / the one taken is retracted
    m.mode = mode
    st = out.state
    if out.ended_rejected and out.final_state is not None:  # the ended episode's last hypotheses, now rejected
        st = out.final_state
    if st is not None and (out.phase != IDLE or out.ended_rejected):
        m.behaviours = [b for b, _ in st.labels]
        m.objects = [o for _, o in st.labels]
        m.signals = [float(v) for v in st.signals]
        m.cumulative_errors = [float(v) for v in st.errors]
        m.elapsed = float(st.elapsed)
        m.frames = int(st.frames)
    return m


def decision_msg(out: FrameOutput, mode: str) -> DecisionMsg:
    """Decision of the frame that made it (``out.decision`` must be set)."""
    d = out.decision
    if d is None:
        raise ValueError("decision_msg: the frame output carries no decision")
    m = DecisionMsg()
    m.header.stamp = stamp(out.decision_stamp_us or out.stamp_us)
    m.header.frame_id = out.world_frame
    m.episode = int(out.episode)
    m.behaviour = d.behaviour
    m.object = d.object
    m.object_position = Point(*[float(v) for v in d.object_position])
    m.ratio = float(d.ratio)
    m.threshold = float(d.threshold)
    m.latency = float(d.elapsed)
    m.frames = int(d.frame) + 1
    m.mode = mode
    return m


def _id16(v) -> int:
    """A TCM / LED id as the message's uint16; an id it cannot hold (a corrupt frame) is sent as 0 (no such id)."""
    v = int(v)
    return v if 0 <= v <= MAX_ID else 0


def marker_frame_msg(out: FrameOutput) -> MarkerFrameMsg:
    """The bridged marker frame of a processed frame (stamped with its output time, in the world frame)."""
    if out.frame is None:
        raise ValueError("marker_frame_msg: the frame output carries no marker frame")
    return frame_msg(out.frame, out.stamp_us, out.world_frame)


def frame_msg(f, stamp_us: int, frame_id: str) -> MarkerFrameMsg:
    """``dmp_recognition/MarkerFrame`` of a :class:`~dmp_recognition.mocap.processing.MarkerFrame`: stamp
    ``stamp_us`` (microseconds since the epoch, clamped to a ROS time), positions in metres (NaN where not visible),
    ids outside 0-65535 sent as 0."""
    m = MarkerFrameMsg()
    m.header.stamp = stamp(stamp_us)
    m.header.frame_id = frame_id
    m.sequence = max(0, int(f.sequence))
    m.device_time = float(f.device_time)
    m.tcm_ids = [_id16(v) for v in f.tcm_id]
    m.led_ids = [_id16(v) for v in f.led_id]
    m.names = list(f.names)
    m.positions = [Point(float(p[0]), float(p[1]), float(p[2])) for p in f.position]
    m.visible = [bool(v) for v in f.visible]
    m.status = [int(v) for v in f.status]
    return m


def _transform(parent: str, child: str, pos, ts: rospy.Time) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp = ts
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in pos)
    t.transform.rotation.w = 1.0
    return t


def transforms(out: FrameOutput, params: RecognizerParams) -> list:
    """TF of the visible wrist and of every object with a known position (identity rotations)."""
    ts = stamp(out.stamp_us)
    tfs = []
    if out.wrist is not None:
        tfs.append(_transform(out.world_frame, params.frames.wrist, out.wrist, ts))
    for obj, pos in out.objects.items():
        tfs.append(_transform(out.world_frame, params.frames.object_prefix + obj, pos, ts))
    return tfs


def signal_colour(relative: float) -> tuple:
    """RGBA of a hypothesis whose signal is ``relative`` times the highest one (0..1): blue -> red."""
    c = min(max(float(relative), 0.0), 1.0)
    return (c, 0.2, 1.0 - c, 0.3 + 0.7 * c)


def _rgba(c: tuple) -> ColorRGBA:
    return ColorRGBA(*c)


def _marker(ns: str, mid: int, kind: int, frame_id: str, ts: rospy.Time) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = ts
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def visualization_msg(out: FrameOutput, params: RecognizerParams, observed: list, paths) -> MarkerArray:
    """rviz markers of the current (or last) episode.

    Parameters
    ----------
    out : FrameOutput
        The frame being published (stamp, frame id, objects, state, decision phase).
    params : RecognizerParams
    observed : list of array (3,)
        Observed wrist positions of the episode, metres.
    paths : tuple (labels, positions (S, H, 3)) or None
        Simulated paths of the hypotheses (:meth:`RecognizerPipeline.simulated_paths`).
    """
    op = params.output
    ts = stamp(out.stamp_us)
    fid = out.world_frame
    arr = MarkerArray()
    clear = Marker()
    clear.header.frame_id, clear.header.stamp, clear.action = fid, ts, Marker.DELETEALL
    arr.markers.append(clear)
    st = out.state
    decided = st.decision if st is not None else None
    for j, (obj, pos) in enumerate(sorted(out.objects.items())):
        s = _marker("objects", j, Marker.SPHERE, fid, ts)
        s.pose.position = Point(*[float(v) for v in pos])
        s.scale.x = s.scale.y = s.scale.z = op.object_scale
        s.color = _rgba(DECIDED_OBJECT_COLOUR if decided is not None and decided.object == obj else OBJECT_COLOUR)
        arr.markers.append(s)
        txt = _marker("object_labels", j, Marker.TEXT_VIEW_FACING, fid, ts)
        txt.pose.position = Point(float(pos[0]), float(pos[1]), float(pos[2]) + op.object_scale)
        txt.scale.z = op.object_scale * TEXT_HEIGHT_FACTOR
        txt.color = _rgba(OBSERVED_COLOUR)
        txt.text = obj
        arr.markers.append(txt)
    if len(observed) >= 2:
        line = _marker("observed", 0, Marker.LINE_STRIP, fid, ts)
        line.scale.x = op.line_width
        line.color = _rgba(OBSERVED_COLOUR)
        line.points = [Point(float(p[0]), float(p[1]), float(p[2])) for p in observed]
        arr.markers.append(line)
    if paths is not None and st is not None:
        labels, xs = paths
        sig = np.asarray(st.signals, dtype=float)
        top = float(sig.max()) if sig.size and math.isfinite(float(sig.max())) and sig.max() > 0 else 1.0
        for k, (b, o) in enumerate(labels):
            line = _marker("hypotheses", k, Marker.LINE_STRIP, fid, ts)
            won = decided is not None and decided.hypothesis == k
            line.scale.x = op.line_width * (DECIDED_WIDTH_FACTOR if won else 1.0)
            line.color = _rgba(signal_colour(sig[k] / top if k < sig.size else 0.0))
            line.points = [Point(float(p[0]), float(p[1]), float(p[2])) for p in xs[:, k]]
            arr.markers.append(line)
            txt = _marker("hypothesis_labels", k, Marker.TEXT_VIEW_FACING, fid, ts)
            end = xs[-1, k]
            txt.pose.position = Point(float(end[0]), float(end[1]), float(end[2]) + op.line_width * LABEL_LIFT_FACTOR)
            txt.scale.z = op.object_scale * TEXT_HEIGHT_FACTOR * LABEL_SIZE_FACTOR
            txt.color = line.color
            txt.text = f"{b}/{o} {sig[k]:.2f}" if k < sig.size else f"{b}/{o}"
            arr.markers.append(txt)
    return arr
