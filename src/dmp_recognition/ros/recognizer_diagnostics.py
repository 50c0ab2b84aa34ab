"""Diagnostics of the recognizer node (diagnostic_updater tasks) from plain data, testable without roscore.

:class:`Monitor` keeps a sliding window (``diagnostics.window`` seconds) of per-frame records (receive time,
wrist visibility, input and processing latency) and the counter history; the ``fill_*`` functions write one
``diagnostic_updater.DiagnosticStatusWrapper`` each:

- ``input``: input rate against ``input.expected_rate_hz``, stale stream, undecodable / out-of-order /
  duplicate frames, frames dropped upstream (driver sequence gaps) and here (queue overflow), time resets,
  jumps forward in time and implausible frame intervals;
- ``latency``: input latency (node receive - driver ``utime``) and processing latency (receive -> published),
  median / p99 / max in ms, late frames, queue depth;
- ``markers``: wrist occlusions (fraction of the window), missing wrist / objects, NaN positions, unknown
  markers, positions ignored by the plausibility gates (workspace, speed, acceleration);
- ``episodes``: phase, counts, last decision, threshold, mode, model, episodes that could not start, episodes
  ended by a time jump, decisions refused (position outside the workspace: an error);
- ``driver``: the VZ4000 driver's own ``driver_status_t`` when its channel is subscribed.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from dmp_recognition.rate_meter import RateMeter
from dmp_recognition.ros.params import RecognizerParams
from dmp_recognition.ros.recognizer_pipeline import PipelineCounters

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
DRIVER_STATE_NAMES = {0: "disconnected", 1: "connecting", 2: "connected"}
DRIVER_STATUS_TIMEOUT_FACTOR = 3.0  # driver status older than this many stale timeouts (>= 3 s) -> warning
MS = 1e3
#: counters of the plausibility gates (recognizer_pipeline) -> how the diagnostics name them
GATE_COUNTERS = {
    "outside_workspace": "wrist outside the workspace",
    "object_outside_workspace": "objects outside the workspace",
    "implausible_speed": "wrist speed above the gate",
    "implausible_acceleration": "wrist acceleration above the gate",
}


@dataclass
class FrameRecord:
    """One processed or dropped frame in the window (times s; latencies s, NaN when unknown)."""

    mono: float
    wrist_visible: bool
    input_latency: float
    processing_latency: float


def _stats_ms(values) -> tuple:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return (math.nan, math.nan, math.nan)
    return (float(np.median(a)) * MS, float(np.percentile(a, 99)) * MS, float(a.max()) * MS)


class Monitor:
    """Sliding-window measurements for the diagnostics (thread-safe): the input rate from a
    :class:`~dmp_recognition.rate_meter.RateMeter`, per-frame records for latency and occlusion.

    Parameters
    ----------
    params : RecognizerParams
    clock : callable, optional (default: time.monotonic)
    """

    def __init__(self, params: RecognizerParams, clock=time.monotonic) -> None:
        self.params = params
        self.clock = clock
        self.window = params.diagnostics.window
        self._frames: deque = deque()
        self._history: deque = deque()
        self._lock = threading.Lock()
        self.started = clock()
        self._rate = RateMeter(window_s=self.window, clock=clock)
        self.late = 0
        self.driver_status = None
        self.driver_status_mono: float | None = None
        self.status_errors = 0

    def record(self, receive_mono: float, done_mono: float, wrist_visible: bool, input_latency: float) -> None:
        """Add a frame: monotonic receive and publish-done times (s), wrist visibility, input latency (s)."""
        lat = input_latency if self.params.diagnostics.check_input_latency else math.nan
        with self._lock:
            if math.isfinite(lat) and lat > self.params.diagnostics.late_threshold:
                self.late += 1
            self._frames.append(FrameRecord(receive_mono, bool(wrist_visible), lat, done_mono - receive_mono))
            self._rate.tick(now=max(receive_mono, self._rate.last_time or receive_mono))
            self._trim(done_mono)

    @property
    def last_frame_mono(self) -> float | None:
        """Monotonic receive time of the last frame, s (None before the first)."""
        return self._rate.last_time

    def input_rate(self, now: float | None = None) -> float:
        """Frames per second received over the window (over the monitor's age while it is younger), Hz."""
        with self._lock:
            return self._rate.rate(now=self.clock() if now is None else now)

    def record_driver_status(self, status, mono: float) -> None:
        """Keep the last decoded ``driver_status_t``."""
        with self._lock:
            self.driver_status, self.driver_status_mono = status, mono

    def _trim(self, now: float) -> None:
        lo = now - self.window
        while self._frames and self._frames[0].mono < lo:
            self._frames.popleft()

    def frames(self) -> list:
        """Records of the window."""
        with self._lock:
            self._trim(self.clock())
            return list(self._frames)

    def deltas(self, counters: PipelineCounters, extra: dict) -> dict:
        """Increase of every scalar counter (and of ``extra``) over the window."""
        now = self.clock()
        flat = {k: v for k, v in counters.__dict__.items() if isinstance(v, int)}
        flat.update(extra)
        with self._lock:
            self._history.append((now, flat))
            while len(self._history) > 1 and self._history[1][0] <= now - self.window:
                self._history.popleft()
            old = self._history[0][1]
        return {k: v - old.get(k, 0) for k, v in flat.items()}


# ---------------------------------------------------------------------------------------------------------------
# tasks
# ---------------------------------------------------------------------------------------------------------------
def _worst(levels: list) -> int:
    return max(levels) if levels else OK


def fill_input(stat, snap: dict, monitor: Monitor, queue_info: dict, deltas: dict):
    """``input`` task. ``queue_info``: depth, high_water, overflows, receiver_alive, receiver_error."""
    p = monitor.params
    c: PipelineCounters = snap["counters"]
    now = monitor.clock()
    rate = monitor.input_rate(now)
    exp = p.input.expected_rate_hz
    tol = p.diagnostics.rate_tolerance
    levels, msgs = [], []
    if not queue_info.get("receiver_alive", True):
        levels.append(ERROR)
        msgs.append(f"LCM receive thread stopped: {queue_info.get('receiver_error')}")
    if monitor.last_frame_mono is None:
        if now - monitor.started > p.diagnostics.stale_timeout:
            levels.append(ERROR)
            msgs.append(f"no marker frames on {p.input.channel}")
    elif now - monitor.last_frame_mono > p.diagnostics.stale_timeout:
        levels.append(ERROR)
        msgs.append(f"stale: no frame for {now - monitor.last_frame_mono:.1f} s")
    elif abs(rate - exp) > tol * exp:
        levels.append(WARN)
        msgs.append(f"input rate {rate:.1f} Hz, expected {exp:g} Hz")
    lost = deltas.get("sequence_gaps", 0) + deltas.get("queue_overflows", 0)
    if lost:
        levels.append(WARN)
        msgs.append(f"{lost} frames dropped in the last {monitor.window:g} s")
    bad = {
        k: deltas.get(k, 0)
        for k in ("undecodable", "out_of_order", "invalid_time", "time_jumps", "implausible_interval")
    }
    if any(bad.values()):
        levels.append(WARN)
        msgs.append(", ".join(f"{v} {k.replace('_', ' ')}" for k, v in bad.items() if v))
    level = _worst(levels)
    stat.summary(level, "; ".join(msgs) if msgs else f"receiving at {rate:.1f} Hz")
    stat.add("LCM URL", p.input.lcm_url or "(LCM default)")
    stat.add("Channel", p.input.channel)
    stat.add("Input rate (Hz)", f"{rate:.2f}")
    stat.add("Expected rate (Hz)", f"{exp:g}")
    stat.add("Messages", c.messages)
    stat.add("Frames processed", c.processed)
    stat.add("Undecodable messages", c.undecodable)
    stat.add("Out-of-order frames", c.out_of_order)
    stat.add("Duplicate frames", c.duplicates)
    stat.add("Frames without time", c.invalid_time)
    stat.add("Time resets", c.time_resets)
    stat.add(f"Time jumps (> {p.input.max_frame_gap} s forward)", c.time_jumps)
    floor = p.gates.frame_interval_floor(p.input.expected_rate_hz)
    stat.add(f"Implausible frame intervals (< {floor:.3g} s, dropped)", c.implausible_interval)
    stat.add("Dropped upstream (sequence gaps)", c.sequence_gaps)
    stat.add("Dropped here (queue overflow)", queue_info.get("overflows", 0))
    stat.add("Driver restarts (sequence)", c.sequence_restarts)
    return stat


def fill_latency(stat, monitor: Monitor, queue_info: dict, deltas: dict):
    """``latency`` task."""
    p = monitor.params
    frames = monitor.frames()
    imed, ip99, imax = _stats_ms(f.input_latency for f in frames)
    pmed, pp99, pmax = _stats_ms(f.processing_latency for f in frames)
    levels, msgs = [], []
    if math.isfinite(pp99) and pp99 > p.diagnostics.latency_warn * MS:
        levels.append(WARN)
        msgs.append(f"processing p99 {pp99:.1f} ms > {p.diagnostics.latency_warn * MS:g} ms")
    late = deltas.get("late", 0)
    if late:
        levels.append(WARN)
        msgs.append(f"{late} late frames (input latency > {p.diagnostics.late_threshold * MS:g} ms)")
    stat.summary(
        _worst(levels),
        "; ".join(msgs) if msgs else (f"processing median {pmed:.2f} ms" if math.isfinite(pmed) else "no frames"),
    )
    if p.diagnostics.check_input_latency:
        stat.add("Input latency median (ms)", f"{imed:.3f}")
        stat.add("Input latency p99 (ms)", f"{ip99:.3f}")
        stat.add("Input latency max (ms)", f"{imax:.3f}")
    else:
        stat.add("Input latency", "not measured (check_input_latency false)")
    stat.add("Processing latency median (ms)", f"{pmed:.3f}")
    stat.add("Processing latency p99 (ms)", f"{pp99:.3f}")
    stat.add("Processing latency max (ms)", f"{pmax:.3f}")
    stat.add("Late frames", monitor.late)
    stat.add("Queue depth", queue_info.get("depth", 0))
    stat.add("Queue high water", queue_info.get("high_water", 0))
    return stat


def fill_markers(stat, snap: dict, monitor: Monitor, deltas: dict):
    """``markers`` task."""
    p = monitor.params
    c: PipelineCounters = snap["counters"]
    frames = monitor.frames()
    occl = 1.0 - (sum(f.wrist_visible for f in frames) / len(frames)) if frames else 0.0
    levels, msgs = [], []
    if c.processed and c.wrist_missing == c.processed:
        levels.append(ERROR)
        msgs.append(f"wrist marker {p.wrist_marker!r} is in no frame")
    elif frames and occl > p.diagnostics.occlusion_warn:
        levels.append(WARN)
        msgs.append(f"wrist not visible in {occl:.0%} of the frames")
    never = [o for o in p.objects if o not in snap["held_objects"]]
    if c.processed and never:
        levels.append(WARN)
        msgs.append(f"objects never seen: {', '.join(never)}")
    if deltas.get("nan_positions", 0):
        levels.append(WARN)
        msgs.append(f"{deltas['nan_positions']} NaN positions")
    gated = {k: deltas.get(k, 0) for k in GATE_COUNTERS}
    if any(gated.values()):
        levels.append(WARN)
        msgs.append(
            "implausible positions ignored: " + ", ".join(f"{v} {GATE_COUNTERS[k]}" for k, v in gated.items() if v)
        )
    if snap["unknown_markers"]:
        msgs.append(f"unknown markers: {', '.join(snap['unknown_markers'])}")
    stat.summary(_worst(levels), "; ".join(msgs) if msgs else "wrist and objects tracked")
    stat.add("Wrist marker", p.wrist_marker)
    stat.add("Wrist not visible (fraction of window)", f"{occl:.3f}")
    stat.add("Wrist occluded frames", c.wrist_occluded)
    stat.add("Wrist missing frames", c.wrist_missing)
    stat.add("NaN positions", c.nan_positions)
    stat.add("Frames with unknown markers", c.unknown_marker_frames)
    stat.add("Unknown markers", ", ".join(snap["unknown_markers"]) or "-")
    for obj, marker in p.objects.items():
        stat.add(
            f"Object {obj} (marker {marker}) occluded / missing frames",
            f"{c.object_occluded.get(obj, 0)} / {c.object_missing.get(obj, 0)}",
        )
    stat.add("Objects with a known position", ", ".join(snap["held_objects"]) or "-")
    stat.add("Track-loss resets", c.track_loss_resets)
    g = p.gates
    stat.add("Workspace (m)", f"{list(g.workspace_min)} .. {list(g.workspace_max)}")
    for key, label in GATE_COUNTERS.items():
        stat.add(f"Ignored: {label}", getattr(c, key))
    return stat


def fill_episodes(stat, snap: dict, deltas: dict):
    """``episodes`` task."""
    c: PipelineCounters = snap["counters"]
    levels, msgs = [], []
    if deltas.get("episode_errors", 0):
        levels.append(WARN)
        msgs.append(f"{deltas['episode_errors']} episodes could not start: {snap['last_error']}")
    if deltas.get("internal_errors", 0):
        levels.append(ERROR)
        msgs.append(f"{deltas['internal_errors']} internal errors: {snap['last_error']}")
    if deltas.get("decisions_refused", 0):
        levels.append(ERROR)
        msgs.append(f"{deltas['decisions_refused']} decisions refused (position outside the workspace)")
    if deltas.get("episodes_ended_by_time_jump", 0):
        levels.append(WARN)
        msgs.append(f"{deltas['episodes_ended_by_time_jump']} episodes ended by a jump forward in time")
    if deltas.get("onsets_missing_objects", 0):
        levels.append(WARN)
        msgs.append(f"{deltas['onsets_missing_objects']} episodes started without every object")
    summary = f"{snap['phase']}, episode {snap['episode']}, {c.decisions} decisions"
    stat.summary(_worst(levels), "; ".join(msgs) if msgs else summary)
    stat.add("Phase", snap["phase"])
    stat.add("Episode", snap["episode"])
    stat.add("Episodes", c.episodes)
    stat.add("Decisions", c.decisions)
    stat.add("Ended without decision", c.undecided)
    stat.add("Ended rejected (no known action)", c.ended_rejected)
    stat.add("Resets", c.resets)
    stat.add("Episodes that could not start", c.episode_errors)
    stat.add("Episodes started without every object", c.onsets_missing_objects)
    stat.add("Internal errors", c.internal_errors)
    stat.add("Episodes ended by a time jump", c.episodes_ended_by_time_jump)
    stat.add("Decisions refused (outside the workspace)", c.decisions_refused)
    stat.add("Last decision", snap["last_decision"] or "-")
    stat.add("Mode", snap["mode"])
    stat.add("Threshold (Upsilon)", f"{snap['threshold']:g}")
    stat.add("Model", snap["model_path"])
    stat.add("Behaviours", ", ".join(snap["behaviours"]))
    stat.add("Change pending (applies at episode end)", str(snap["pending_change"]))
    stat.add("Last error", snap["last_error"] or "-")
    return stat


def fill_driver(stat, monitor: Monitor):
    """``driver`` task: the VZ4000 driver's last ``driver_status_t``."""
    p = monitor.params
    s, mono = monitor.driver_status, monitor.driver_status_mono
    if s is None:
        stat.summary(OK, f"no driver status on {p.input.status_channel} (replayed log or no driver)")
        return stat
    age = monitor.clock() - mono
    levels, msgs = [], []
    state = DRIVER_STATE_NAMES.get(int(s.connection_state), str(s.connection_state))
    if age > max(DRIVER_STATUS_TIMEOUT_FACTOR, DRIVER_STATUS_TIMEOUT_FACTOR * p.diagnostics.stale_timeout):
        levels.append(WARN)
        msgs.append(f"driver status {age:.1f} s old")
    if state != "connected":
        levels.append(WARN)
        msgs.append(f"driver {state}: {s.last_error}")
    level = int(getattr(s, "level", 0))  # the driver's own diagnosis (driver_status_t.LEVEL_*)
    diagnosis = str(getattr(s, "diagnosis", "") or "")
    if level > 0 or diagnosis:
        levels.append(ERROR if level >= 2 else WARN if level == 1 else OK)
        if diagnosis:
            msgs.append(f"driver: {diagnosis}")
    stat.summary(_worst(levels), "; ".join(msgs) if msgs else f"driver connected ({s.source})")
    stat.add("Source", s.source)
    stat.add("Connection", state)
    stat.add("Device input rate (Hz)", f"{s.input_rate_hz:.2f}")
    stat.add("Publish rate (Hz)", f"{s.publish_rate_hz:.2f}")
    stat.add("Driver diagnosis", diagnosis or "-")
    for key in (
        "frames_parsed",
        "frames_published",
        "frames_repeated",
        "frames_half_updated",
        "frames_dropped",
        "parse_errors",
        "jump_rejections",
        "reconnects",
        "time_rejections",
        "time_resets",
        "internal_errors",
        "bytes_overflowed",
    ):
        stat.add(key.replace("_", " ").capitalize(), int(getattr(s, key)))
    stat.add("Last error", s.last_error or "-")
    stat.add("Undecodable status messages", monitor.status_errors)
    return stat
