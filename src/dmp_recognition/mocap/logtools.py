"""LCM log tools: read marker frames from an LCM log, turn a recording into trials of the on-disk format, and
run the wheel's ``lcm-logger`` as a child process.

Recording: ``lcm-logger --lcm-url=URL FILE`` (or :class:`LcmLoggerProcess`). Replay: ``lcm-logplayer`` or
:func:`read_marker_log`. Conversion (``scripts/lcm_log_to_trials``): the wrist's positions are put on a uniform
time grid at the frame rate (missing frames NaN), motions are segmented with
:func:`dmp_recognition.preprocessing.segment_motions` (speed threshold 0.05 m/s, minimum rest, minimum motion
duration), segments that are mostly unobserved (interpolated across an occlusion) are skipped, each motion is
padded with some of the surrounding rest (trials include rests so that trimming matters), labelled from the
command line (one label for all, a labels file, or the simulator's trial events recorded in the log) and
written with :func:`dmp_recognition.datasets.trials.write_trials`.

Recording hygiene (the command line applies it; the functions are public for other recorders):
:func:`scan_log` finds a log cut mid-event (or damaged between events), :func:`mark_truncated` motions that
begin or end mid-motion (no observed rest frame between the trial's edge and the motion, e.g. the first motion
of a recording started while the actor moved), :func:`find_duplicates` byte-identical or near-identical trials
(a replayed or looped stream recorded twice), :func:`check_labels` labels the model does not know, and
:func:`assign_splits` the stratified, seeded train / validation / test split that keeps earlier assignments.
"""

from __future__ import annotations

import argparse
import json
import math
import mmap
import os
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, write_trials
from dmp_recognition.mocap.config import DEFAULT_FRAMES_CHANNEL, DEFAULT_SIM_EVENTS_CHANNEL
from dmp_recognition.mocap.errors import LogToolError
from dmp_recognition.preprocessing import DEFAULT_SPEED_THRESHOLD

DEFAULT_MIN_REST_S = 0.3
DEFAULT_MIN_MOTION_S = 0.3
DEFAULT_PAD_S = 0.5
DEFAULT_MIN_VISIBLE_FRACTION = 0.8
DEFAULT_DUPLICATE_TOL_M = 0.002  # a repetition by a person differs by centimetres; marker noise is sub-millimetre
DEFAULT_FRACTIONS = (0.6, 0.2, 0.2)  # train, validation, test
SPLITS = ("train", "validation", "test")
LCM_LOG_SYNC = 0xEDA1DA01
LCM_LOG_HEADER = struct.Struct(">IqqII")  # sync, event number, timestamp (us), channel length, data length


@dataclass
class MarkerLog:
    """Marker frames of one LCM log channel, as arrays.

    Attributes
    ----------
    utime : array of int64, shape (N,)
        Host receive times, microseconds since the Unix epoch.
    device_time : array, shape (N,)
        Device times, seconds (NaN when absent).
    sequence : array of int64, shape (N,)
    names : list of str
        Configured marker names seen in the log.
    positions : dict of str to array, shape (N, 3)
        World positions in metres, NaN where the marker was not visible or absent.
    """

    utime: np.ndarray
    device_time: np.ndarray
    sequence: np.ndarray
    names: list
    positions: dict
    path: str = ""
    channel: str = DEFAULT_FRAMES_CHANNEL
    undecodable: int = 0  # events on the channel that did not decode as marker_frame_t (damaged payloads)

    def __len__(self) -> int:
        return int(self.utime.shape[0])

    def times(self, source: str = "auto") -> np.ndarray:
        """Frame times in seconds: ``"device"`` time, ``"host"`` receive time, or ``"auto"`` (device time when
        it is finite everywhere and non-decreasing, else host time)."""
        host = self.utime.astype(np.float64) * 1e-6
        if source == "host":
            return host
        dev_ok = np.isfinite(self.device_time).all() and (len(self) < 2 or (np.diff(self.device_time) >= 0).all())
        if source == "device":
            if not dev_ok:
                raise LogToolError("device time is missing or not monotonic in this log; use --time host")
            return self.device_time.copy()
        if source != "auto":
            raise LogToolError(f"time source must be device, host or auto, got {source!r}")
        return self.device_time.copy() if dev_ok else host


@dataclass
class Segment:
    """One motion found in a log: grid index range and times (s, the log's time base)."""

    start: int
    stop: int
    motion_start: int
    motion_stop: int
    t_start: float
    t_stop: float
    utime_start: int
    utime_stop: int
    visible_fraction: float
    label: tuple = (None, None)
    meta: dict = field(default_factory=dict)
    truncated: str = ""  # "", "start", "end" or "start and end" (see mark_truncated)
    edge_speed: float = math.nan  # m/s at the truncated edge (first frame, or last for "end")
    reason: str = ""  # why a skipped segment was skipped: "occluded" (mostly unobserved) or "return"


def read_marker_log(path: str | os.PathLike, channel: str = DEFAULT_FRAMES_CHANNEL) -> MarkerLog:
    """All ``marker_frame_t`` events of ``channel`` in the LCM log at ``path``.

    Raises
    ------
    LogToolError
        The file cannot be read, or holds no frame on ``channel``.
    """
    import lcm

    from dmp_recognition_lcm import marker_frame_t

    path = str(path)
    if not os.path.isfile(path):
        raise LogToolError(f"no LCM log at {path}")
    try:
        log = lcm.EventLog(path, "r")
    except (OSError, ValueError, RuntimeError) as exc:
        raise LogToolError(f"cannot open LCM log {path}: {exc}") from exc
    utime, dev, seq, rows = [], [], [], []
    names: list = []
    bad = 0
    try:
        for ev in log:
            if ev.channel != channel:
                continue
            try:
                msg = marker_frame_t.decode(ev.data)
            except ValueError:
                bad += 1
                continue
            utime.append(msg.utime)
            dev.append(msg.device_time)
            seq.append(msg.sequence)
            frame = {}
            for name, p, vis in zip(msg.name, msg.position, msg.visible):
                if not name:
                    continue
                if name not in names:
                    names.append(name)
                frame[name] = p if vis else None
            rows.append(frame)
    finally:
        log.close()
    if not rows:
        extra = f" ({bad} events on it did not decode as marker_frame_t)" if bad else ""
        raise LogToolError(f"{path}: no marker frames on channel {channel!r}{extra}")
    n = len(rows)
    positions = {name: np.full((n, 3), np.nan) for name in names}
    for i, frame in enumerate(rows):
        for name, p in frame.items():
            if p is not None:
                positions[name][i] = p
    return MarkerLog(
        utime=np.asarray(utime, dtype=np.int64),
        device_time=np.asarray(dev, dtype=float),
        sequence=np.asarray(seq, dtype=np.int64),
        names=names,
        positions=positions,
        path=path,
        channel=channel,
        undecodable=bad,
    )


def read_sim_events(path: str | os.PathLike, channel: str = DEFAULT_SIM_EVENTS_CHANNEL) -> list:
    """Simulator trial events (``sim_trial_event_t``) recorded in a log, as dicts in log order."""
    import lcm

    from dmp_recognition_lcm import sim_trial_event_t

    out = []
    log = lcm.EventLog(str(path), "r")
    try:
        for ev in log:
            if ev.channel != channel:
                continue
            m = sim_trial_event_t.decode(ev.data)
            out.append(
                {
                    "utime": m.utime,
                    "event": m.event,
                    "trial_index": m.trial_index,
                    "num_trials": m.num_trials,
                    "trial_id": m.trial_id,
                    "behaviour": m.behaviour,
                    "object": m.object,
                    "device_time": m.device_time,
                    "num_frames": m.num_frames,
                }
            )
    finally:
        log.close()
    return out


def estimate_rate(t: np.ndarray) -> float:
    """Frame rate (Hz, rounded to 0.01 Hz) from the median time step of ``t`` (s)."""
    dts = np.diff(np.unique(t))
    if dts.size == 0:
        raise LogToolError("need at least two distinct frame times to estimate the rate")
    return round(1.0 / float(np.median(dts)), 2)


def to_grid(t: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Uniform grid for frame times ``t`` (s): grid times (G,) and each frame's grid index (N,)."""
    if t.shape[0] == 0:
        raise LogToolError("no frames")
    k = np.round((t - t[0]) * rate_hz).astype(np.int64)
    if (k < 0).any():
        raise LogToolError("frame times go backwards; use --time host")
    g = int(k.max()) + 1
    return t[0] + np.arange(g) / rate_hz, k


def segment_log(
    log: MarkerLog,
    wrist: str = "wrist",
    speed_threshold: float = DEFAULT_SPEED_THRESHOLD,
    min_rest_s: float = DEFAULT_MIN_REST_S,
    min_motion_s: float = DEFAULT_MIN_MOTION_S,
    pad_s: float = DEFAULT_PAD_S,
    min_visible_fraction: float = DEFAULT_MIN_VISIBLE_FRACTION,
    rate_hz: float | None = None,
    time_source: str = "auto",
) -> tuple:
    """Motions of marker ``wrist`` in the log.

    Returns
    -------
    segments : list of Segment
        Kept motions, in time order, padded by up to ``pad_s`` seconds of rest on each side (never beyond
        half-way to the neighbouring motion).
    skipped : list of Segment
        Speed runs dropped because less than ``min_visible_fraction`` of their frames were observed.
    grid : dict
        ``t`` (G,) grid times, ``hand`` (G, 3), ``utime`` (G,), ``frame`` (G,) log frame index (-1: none),
        ``rate_hz``.
    """
    from dmp_recognition.preprocessing import PreprocessingError, segment_motions, speed

    if wrist not in log.positions:
        raise LogToolError(f"no marker named {wrist!r} in the log (names: {log.names})")
    t = log.times(time_source)
    rate = rate_hz or estimate_rate(t)
    tg, k = to_grid(t, rate)
    hand = np.full((tg.shape[0], 3), np.nan)
    frame = np.full(tg.shape[0], -1, dtype=np.int64)
    hand[k] = log.positions[wrist]
    frame[k] = np.arange(len(log))
    ut = np.interp(np.arange(tg.shape[0]), k, log.utime.astype(np.float64)).astype(np.int64)
    observed = np.isfinite(hand).all(axis=1)
    if observed.sum() < 2:
        raise LogToolError(f"marker {wrist!r} is visible in fewer than two frames")
    try:
        runs = segment_motions(tg, hand, threshold=speed_threshold, min_rest_s=min_rest_s, min_motion_s=min_motion_s)
        wrist_speed = speed(tg, hand)
    except PreprocessingError as exc:
        raise LogToolError(f"cannot segment the wrist motion: {exc}") from exc
    kept: list[tuple[int, int, float]] = []
    skipped: list[tuple[int, int, float]] = []
    for a, b in runs:
        frac = float(observed[a:b].mean())
        (kept if frac >= min_visible_fraction else skipped).append((a, b, frac))
    pad = int(round(pad_s * rate))
    segments = []
    for i, (a, b, frac) in enumerate(kept):
        lo_limit = 0 if i == 0 else (kept[i - 1][1] + a) // 2
        hi_limit = tg.shape[0] if i == len(kept) - 1 else (b + kept[i + 1][0]) // 2
        s0, s1 = max(a - pad, lo_limit), min(b + pad, hi_limit)
        segments.append(
            Segment(
                start=s0,
                stop=s1,
                motion_start=a,
                motion_stop=b,
                t_start=float(tg[s0]),
                t_stop=float(tg[s1 - 1]),
                utime_start=int(ut[s0]),
                utime_stop=int(ut[s1 - 1]),
                visible_fraction=frac,
            )
        )
    skipped_segs = [
        Segment(
            start=a,
            stop=b,
            motion_start=a,
            motion_stop=b,
            t_start=float(tg[a]),
            t_stop=float(tg[b - 1]),
            utime_start=int(ut[a]),
            utime_stop=int(ut[b - 1]),
            visible_fraction=frac,
            reason="occluded",
        )
        for a, b, frac in skipped
    ]
    grid = {
        "t": tg,
        "hand": hand,
        "utime": ut,
        "frame": frame,
        "rate_hz": rate,
        "speed": wrist_speed,
        "observed": observed,
    }
    mark_truncated(segments, grid, speed_threshold)
    return segments, skipped_segs, grid


def mark_truncated(segments: list, grid: dict, speed_threshold: float = DEFAULT_SPEED_THRESHOLD) -> list:
    """Set ``Segment.truncated`` of motions that begin or end mid-motion; returns the truncated ones.

    A trial is whole when at least one *observed* frame at rest (speed <= ``speed_threshold``, m/s) lies between
    its first frame and the motion onset, and one between the motion end and its last frame. A recording
    started (or stopped) while the actor moved, or a motion that comes out of (goes into) an occlusion, has
    none: the onset (end) of that motion was never seen.
    """
    rest = grid["observed"] & (grid["speed"] <= speed_threshold)
    out = []
    for s in segments:
        where = [
            name
            for name, a, b in (("start", s.start, s.motion_start), ("end", s.motion_stop, s.stop))
            if not rest[a:b].any()
        ]
        s.truncated = " and ".join(where)
        if where:
            s.edge_speed = float(grid["speed"][s.stop - 1 if where == ["end"] else s.start])
            out.append(s)
    return out


@dataclass
class LogScan:
    """Integrity of an LCM log file: complete events, and bytes that belong to no complete event (bytes)."""

    path: str
    size: int
    events: int
    tail_bytes: int  # an incomplete last event: the recording was cut (logger killed, disk full, copy cut)
    skipped_bytes: int  # garbage between events (LCM's reader skips it silently)

    @property
    def ok(self) -> bool:
        """True when every byte belongs to a complete event."""
        return self.tail_bytes == 0 and self.skipped_bytes == 0

    def describe(self) -> str:
        """One line saying what is wrong (empty when :attr:`ok`)."""
        parts = []
        if self.tail_bytes:
            parts.append(
                f"ends mid-event ({self.tail_bytes} bytes of an incomplete last event after "
                f"{self.events} complete events: the recording was cut)"
            )
        if self.skipped_bytes:
            parts.append(f"holds {self.skipped_bytes} bytes of damaged data between events")
        return f"{self.path} " + " and ".join(parts) if parts else ""


def scan_log(path: str | os.PathLike) -> LogScan:
    """Walk the event headers of the LCM log at ``path`` (28-byte big-endian header, channel, payload).

    ``lcm.EventLog`` stops silently at an incomplete last event and skips damaged bytes; this tells both.
    """
    path = str(path)
    size = os.path.getsize(path)
    events = tail = skipped = 0
    if size == 0:
        return LogScan(path, 0, 0, 0, 0)
    sync = LCM_LOG_SYNC.to_bytes(4, "big")
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        pos = 0
        while pos < size:
            if mm[pos : pos + 4] != sync:
                nxt = mm.find(sync, pos + 1)
                skipped += (size if nxt < 0 else nxt) - pos
                if nxt < 0:
                    break
                pos = nxt
                continue
            if size - pos < LCM_LOG_HEADER.size:
                tail = size - pos
                break
            _, _, _, clen, dlen = LCM_LOG_HEADER.unpack_from(mm, pos)
            end = pos + LCM_LOG_HEADER.size + clen + dlen
            if end > size:
                tail = size - pos
                break
            events += 1
            pos = end
    return LogScan(path, size, events, tail, skipped)


def read_labels_file(path: str | os.PathLike) -> list:
    """Labels ``[(behaviour, object), ...]`` from a file.

    Accepted: JSON (a list of ``[behaviour, object]`` pairs or of objects with ``behaviour`` and ``object``,
    or a mapping with such a ``trials`` list, e.g. the sidecar of the shipped log), or text with one
    ``behaviour,object`` (or ``behaviour object``) per line (``#`` comments).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise LogToolError(f"cannot read labels file {p}: {exc}") from exc
    items = None
    if p.suffix.lower() == ".json" or text.lstrip().startswith(("[", "{")):
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise LogToolError(f"{p}: invalid JSON: {exc}") from exc
        items = data.get("trials") if isinstance(data, dict) else data
        if not isinstance(items, list):
            raise LogToolError(f"{p}: expected a list of labels or a mapping with 'trials'")
        out = []
        for k, it in enumerate(items):
            if isinstance(it, dict) and "behaviour" in it and "object" in it:
                out.append((it["behaviour"], it["object"]))
            elif isinstance(it, (list, tuple)) and len(it) == 2:
                out.append((it[0], it[1]))
            else:
                raise LogToolError(f"{p}: label {k} is neither [behaviour, object] nor {{behaviour, object}}")
        return [(str(b), str(o)) for b, o in out]
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [s.strip() for s in line.replace(",", " ").split()]
        if len(parts) != 2:
            raise LogToolError(f"{p}:{n}: expected 'behaviour,object', got {line!r}")
        out.append((parts[0], parts[1]))
    return out


def labels_from_sim_events(segments: list, events: list) -> list:
    """Label each segment with the simulator trial whose [start, end] host times overlap it most."""
    starts = {e["trial_index"]: e for e in events if e["event"] == "start"}
    ends = {e["trial_index"]: e for e in events if e["event"] == "end"}
    spans = [(i, starts[i]["utime"], ends[i]["utime"], starts[i]) for i in sorted(starts) if i in ends]
    if not spans:
        raise LogToolError(
            f"the log holds no simulator trial events on {DEFAULT_SIM_EVENTS_CHANNEL!r} (or the "
            "channel given to --labels-from-sim): the simulator publishes them only when started "
            "with --events-lcm-url URL (the URL the logger records); label this log with "
            "--labels FILE or --behaviour/--object instead"
        )
    labels = []
    for s in segments:
        best, best_overlap = None, 0
        for _, a, b, ev in spans:
            overlap = min(b, s.utime_stop) - max(a, s.utime_start)
            if overlap > best_overlap:
                best, best_overlap = ev, overlap
        if best is None:
            raise LogToolError(f"motion at t = {s.t_start:.2f} .. {s.t_stop:.2f} s overlaps no simulator trial")
        labels.append((best["behaviour"] or None, best["object"] or None))
        s.meta["sim_trial_id"] = best["trial_id"]
    return labels


def _object_positions(log: MarkerLog, objects: list, frame: np.ndarray, s: Segment) -> dict:
    """Mean position (m) of each object marker over the segment's frames (over the whole log if hidden there)."""
    rows = frame[s.start : s.stop]
    out = {}
    for name in objects:
        vals = log.positions[name][rows[rows >= 0]]
        vals = vals[np.isfinite(vals).all(axis=1)]
        if vals.shape[0] == 0:
            vals = log.positions[name][np.isfinite(log.positions[name]).all(axis=1)]
        if vals.shape[0] == 0:
            raise LogToolError(f"object marker {name!r} is never visible in the log")
        out[name] = vals.mean(axis=0)
    return out


def is_return(hand: np.ndarray, objects: dict) -> bool:
    """True when a motion's wrist path ``hand`` (N, 3, m) ends farther from every object (positions, m) than it
    starts: the hand going back to its start between reaches, not a reach (every behaviour ends at its object)."""
    m = hand[np.isfinite(hand).all(axis=1)]
    if m.shape[0] < 2 or not objects:
        return False
    k = max(1, m.shape[0] // 10)
    a, b = m[:k].mean(axis=0), m[-k:].mean(axis=0)
    near_start = min(float(np.linalg.norm(a - p)) for p in objects.values())
    near_end = min(float(np.linalg.norm(b - p)) for p in objects.values())
    return near_end >= near_start


def _split_returns(log: MarkerLog, objects: list, grid: dict, segments: list) -> tuple:
    keep, returns = [], []
    for s in segments:
        obj_pos = _object_positions(log, objects, grid["frame"], s)
        if is_return(grid["hand"][s.motion_start : s.motion_stop], obj_pos):
            s.reason = "return"
            returns.append(s)
        else:
            keep.append(s)
    return keep, returns


def log_to_trials(
    log: MarkerLog,
    wrist: str = "wrist",
    objects: list | None = None,
    labels: list | None = None,
    behaviour: str | None = None,
    obj: str | None = None,
    split: str | None = None,
    id_prefix: str = "log",
    sim_events: list | None = None,
    skip_returns: bool = False,
    **segment_kw,
) -> tuple:
    """Trials of the on-disk format from a marker log.

    Parameters
    ----------
    log : MarkerLog
    wrist : str, optional (default: "wrist")
        Name of the tracked end-effector marker (becomes ``hand``).
    objects : list of str, optional
        Object marker names (default: every other named marker in the log).
    labels : list of (behaviour, object), optional
        One label per motion, in time order.
    behaviour, obj : str, optional
        One label for every motion (used when ``labels`` and ``sim_events`` are None).
    split : str, optional
        Split assigned to every trial.
    sim_events : list of dict, optional
        Simulator trial events (:func:`read_sim_events`) to label motions by time overlap.
    skip_returns : bool, optional (default: False)
        Move motions that end farther from every object than they start (:func:`is_return`: the hand going
        back between reaches) to ``skipped`` (``reason`` "return") before labels are matched to motions.
    **segment_kw
        Passed to :func:`segment_log` (speed_threshold, min_rest_s, min_motion_s, pad_s, rate_hz, time_source,
        min_visible_fraction).

    Returns
    -------
    trial_set : TrialSet
    segments : list of Segment
    skipped : list of Segment
    """
    segments, skipped, grid = segment_log(log, wrist=wrist, **segment_kw)
    if not segments:
        threshold = segment_kw.get("speed_threshold", DEFAULT_SPEED_THRESHOLD)
        raise LogToolError(f"no motion of {wrist!r} above {threshold} m/s in the log")
    objects = [n for n in log.names if n != wrist] if objects is None else list(objects)
    for name in objects:
        if name not in log.positions:
            raise LogToolError(f"no marker named {name!r} in the log (names: {log.names})")
    if skip_returns:
        segments, returns = _split_returns(log, objects, grid, segments)
        skipped = sorted(skipped + returns, key=lambda seg: seg.start)
        if not segments:
            raise LogToolError(
                f"every motion of {wrist!r} in the log ends farther from the objects than it starts "
                "(only returns?): check the object markers, or use --keep-returns"
            )
    if labels is None and sim_events is not None:
        labels = labels_from_sim_events(segments, sim_events)
    if labels is None:
        labels = [(behaviour, obj)] * len(segments)
    if len(labels) != len(segments):
        found = ", ".join(f"{s.t_start - grid['t'][0]:.2f}-{s.t_stop - grid['t'][0]:.2f} s" for s in segments)
        raise LogToolError(f"{len(labels)} labels for {len(segments)} motions found ({found})")
    frame = grid["frame"]
    trials = []
    for k, (s, (b, o)) in enumerate(zip(segments, labels)):
        if o is not None and o not in objects:
            raise LogToolError(f"label object {o!r} of motion {k} is not among the object markers {objects}")
        obj_pos = _object_positions(log, objects, frame, s)
        t = grid["t"][s.start : s.stop]
        tid = f"{id_prefix}_{k:03d}" + (f"_{b}_{o}" if b and o else "")
        meta = {
            "source_log": os.path.basename(log.path),
            "channel": log.channel,
            "log_time_start": float(t[0]),
            "utime_start": s.utime_start,
            "utime_stop": s.utime_stop,
            "motion_start_time": float(grid["t"][s.motion_start] - t[0]),
            "motion_end_time": float(grid["t"][s.motion_stop - 1] - t[0]),
            "visible_fraction": s.visible_fraction,
            **s.meta,
        }
        try:
            trials.append(
                Trial(
                    t=t - t[0],
                    hand=grid["hand"][s.start : s.stop],
                    objects=obj_pos,
                    behaviour=b,
                    object=o,
                    trial_id=tid,
                    split=split,
                    meta=meta,
                )
            )
        except TrialFormatError as exc:
            raise LogToolError(str(exc)) from exc
    behaviours = sorted({b for b, _ in labels if b})
    ts = TrialSet(
        trials=trials,
        objects=objects,
        behaviours=behaviours,
        rate_hz=float(grid["rate_hz"]),
        dim=3,
        description=f"segmented from LCM log {os.path.basename(log.path)}",
        generator={
            "name": "dmp_recognition.mocap.logtools.log_to_trials",
            "source_log": log.path,
            "wrist": wrist,
            **{k: v for k, v in segment_kw.items() if v is not None},
        },
    )
    return ts, segments, skipped


# -------------------------------------------------------------------------------------------------------------
# recording hygiene: duplicates, labels, splits
# -------------------------------------------------------------------------------------------------------------
def motion_part(trial: Trial) -> np.ndarray:
    """Hand positions (m) of the trial's motion (``meta`` motion_start_time .. motion_end_time, else all)."""
    a, b = trial.meta.get("motion_start_time"), trial.meta.get("motion_end_time")
    if a is None or b is None:
        return trial.hand
    sel = (trial.t >= float(a) - 1e-9) & (trial.t <= float(b) + 1e-9)
    return trial.hand[sel] if sel.sum() >= 2 else trial.hand


def trajectory_distance(a: np.ndarray, b: np.ndarray, max_lag: int = 3, min_overlap: float = 0.8) -> float:
    """Smallest, over frame lags up to ``max_lag``, of the largest distance (m) between co-observed frames of
    two trajectories (N, 3) and (M, 3); inf when their lengths differ by more than ``max_lag`` frames or they
    share fewer than ``min_overlap`` of the shorter one's frames."""
    if abs(a.shape[0] - b.shape[0]) > max_lag:
        return math.inf
    need = min_overlap * min(a.shape[0], b.shape[0])
    best = math.inf
    for lag in range(-max_lag, max_lag + 1):
        x, y = (a[lag:], b) if lag >= 0 else (a, b[-lag:])
        n = min(x.shape[0], y.shape[0])
        d = np.linalg.norm(x[:n] - y[:n], axis=1)
        d = d[np.isfinite(d)]
        if d.size >= max(need, 2):
            best = min(best, float(d.max()))
    return best


def find_duplicates(trials: list, existing: Sequence = (), tol_m: float = DEFAULT_DUPLICATE_TOL_M) -> list:
    """Trials of ``trials`` that repeat an earlier trial (of ``existing`` or earlier in ``trials``).

    Two motions are duplicates when their wrist paths agree within ``tol_m`` metres at every co-observed frame
    (after the best shift of up to 3 frames): a looped or replayed stream recorded twice, or the same log
    converted twice. Returns ``[(trial, id_of_the_earlier_trial, distance_m), ...]``.
    """
    pool = [(tr.trial_id, motion_part(tr)) for tr in existing]
    out = []
    for tr in trials:
        m = motion_part(tr)
        hit = None
        for other_id, om in pool:
            d = trajectory_distance(m, om)
            if d <= tol_m and (hit is None or d < hit[1]):
                hit = (other_id, d)
        if hit is not None:
            out.append((tr, hit[0], hit[1]))
        else:
            pool.append((tr.trial_id, m))
    return out


def model_behaviours(path: str | os.PathLike) -> list:
    """Behaviours of the model folder at ``path`` (loaded and checked by ``BehaviourLibrary.load``)."""
    from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError

    try:
        return list(BehaviourLibrary.load(path).behaviours_)
    except (ModelFormatError, OSError) as exc:
        raise LogToolError(f"cannot read the model {path}: {exc}") from exc


def check_labels(labels: list, known: list | None, source: str) -> None:
    """Raise :class:`LogToolError` for a behaviour label not in ``known`` (None: anything goes)."""
    if not known:
        return
    for k, (b, _) in enumerate(labels):
        if b is not None and b not in known:
            raise LogToolError(
                f"label {b!r} of motion {k} is not a behaviour of {source} ({', '.join(known)}): "
                "a typo? use --allow-new-labels to add a new behaviour"
            )


def split_quota(n: int, fractions: dict) -> dict:
    """Trials per split for ``n`` trials of one class (largest remainder; ties in the order of ``fractions``)."""
    raw = {k: f * n for k, f in fractions.items()}
    quota = {k: int(math.floor(r + 1e-9)) for k, r in raw.items()}
    order = sorted(fractions, key=lambda k: -(raw[k] - quota[k]))
    for k in order[: n - sum(quota.values())]:
        quota[k] += 1
    return quota


def assign_splits(new: list, existing: Sequence = (), fractions=DEFAULT_FRACTIONS, seed: int = 0) -> dict:
    """Assign ``split`` in place to the trials of ``new``, stratified by (behaviour, object) class.

    Per class the split counts of ``existing`` + ``new`` approach ``fractions`` (train, validation, test)
    without moving any existing trial that already has a split (a model trained before never sees a new test
    trial of an old one); existing trials without a split are assigned too. The draw is reproducible (``seed``).

    Returns
    -------
    dict
        ``{(behaviour, object): {"train": n, "validation": n, "test": n, "new": n}}`` after the assignment.
    """
    fr = dict(zip(SPLITS, (float(f) for f in fractions)))
    if len(fr) != 3 or any(not math.isfinite(f) or f < 0 for f in fr.values()) or abs(sum(fr.values()) - 1) > 1e-6:
        raise LogToolError(f"split fractions must be three non-negative numbers summing to 1, got {list(fractions)}")
    rng = np.random.default_rng(seed)
    todo = list(new) + [tr for tr in existing if tr.split is None]
    table: dict = {}
    for tr in list(existing) + list(new):
        table.setdefault(tr.label, {**{k: 0 for k in SPLITS}, "new": 0})
    for tr in existing:
        if tr.split in table[tr.label]:
            table[tr.label][tr.split] += 1
    for label in sorted(table, key=lambda c: (str(c[0]), str(c[1]))):
        group = [tr for tr in todo if tr.label == label]
        row = table[label]
        quota = split_quota(sum(row[k] for k in SPLITS) + len(group), fr)
        for idx in rng.permutation(len(group)):
            k = max(SPLITS, key=lambda name: (quota[name] - row[name], -SPLITS.index(name)))
            group[idx].split = k
            row[k] += 1
        row["new"] = len(group)
    return table


class LcmLoggerProcess:
    """``lcm-logger`` of the lcm wheel recording ``url`` into ``path`` (child process in its own group).

    The venv's ``lcm-logger`` is a Python wrapper; killing it would leave the real logger running, so this starts
    the real binary (``lcm.LCM_BIN_DIR``) directly and stops it with SIGTERM, which flushes the log.
    """

    def __init__(self, url: str, path: str | os.PathLike, channel: str = ".*", force: bool = True) -> None:
        import lcm

        self.binary = os.path.join(lcm.LCM_BIN_DIR, "lcm-logger")
        if not os.path.isfile(self.binary):
            raise LogToolError(f"lcm-logger not found at {self.binary}")
        self.url, self.path, self.channel, self.force = url, str(path), channel, force
        self.proc: subprocess.Popen | None = None

    def start(self, settle_s: float = 0.3) -> LcmLoggerProcess:
        """Start logging; waits ``settle_s`` seconds so that the logger has subscribed."""
        cmd = [self.binary, f"--lcm-url={self.url}", f"--channel={self.channel}", "--quiet"]
        if self.force:
            cmd.append("--force")
        cmd.append(self.path)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        time.sleep(settle_s)
        if self.proc.poll() is not None:
            err = self.proc.stderr.read().decode(errors="replace") if self.proc.stderr else ""
            raise LogToolError(f"lcm-logger exited at start ({self.proc.returncode}): {err.strip()}")
        return self

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM (flushes the log) and wait; returns the exit code."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr:
            self.proc.stderr.close()
        return int(self.proc.returncode)

    def __enter__(self) -> LcmLoggerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# -------------------------------------------------------------------------------------------------------------
# command line
# -------------------------------------------------------------------------------------------------------------


def merge_into_existing(folder, new, replace: bool = False, old: TrialSet | None = None):
    """``new`` trials appended to the trial set already in ``folder`` (nothing recorded before is lost).

    Raises :class:`LogToolError` when dimensions or object names differ, or when a trial id is already there
    (unless ``replace``: then the new trial replaces the old one). ``old``: the folder's trial set, if read.
    """
    from dmp_recognition.datasets.trials import read_trials

    old = read_trials(folder) if old is None else old
    if old.dim != new.dim or set(old.objects) != set(new.objects):
        raise LogToolError(
            f"{folder} holds {old.dim}-D trials with objects {old.objects}; the log gives "
            f"{new.dim}-D with {new.objects}"
        )
    clash = {t.trial_id for t in old.trials} & {t.trial_id for t in new.trials}
    if clash and not replace:
        raise LogToolError(
            f"trial ids {sorted(clash)[:3]} are already in {folder} (use --prefix, or --force to replace them)"
        )
    keep = [t for t in old.trials if t.trial_id not in clash]
    behaviours = list(old.behaviours) + [b for b in new.behaviours if b not in old.behaviours]
    return TrialSet(
        trials=keep + list(new.trials),
        objects=list(old.objects),
        behaviours=behaviours,
        rate_hz=old.rate_hz,
        dim=old.dim,
        units=old.units,
        description=old.description,
        generator=old.generator,
    )


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``scripts/lcm_log_to_trials``."""
    p = argparse.ArgumentParser(
        prog="lcm_log_to_trials",
        description="Convert an LCM log of VZ4000 marker frames into trials of the on-disk trial format: the "
        "wrist motion is segmented by a speed threshold and each motion becomes one labelled trial. "
        "Motions cut by the start or end of the recording and duplicates of trials already converted "
        "are dropped with a warning; each new trial gets a train / validation / test split, "
        "stratified by class.",
        epilog="Exit codes: 0 written (warnings on stderr), 2 refused (nothing written).",
    )
    p.add_argument("log", help="LCM log file (lcm-logger output)")
    p.add_argument("out", help="output trial folder (manifest.json + trials/); an existing one is appended to")
    p.add_argument("--channel", default=DEFAULT_FRAMES_CHANNEL, help="marker frame channel")
    p.add_argument("--wrist", default="wrist", help="name of the wrist marker")
    p.add_argument("--objects", nargs="+", default=None, help="object marker names (default: all others)")
    lab = p.add_argument_group("labels (one of)")
    lab.add_argument("--behaviour", default=None, help="behaviour label of every motion (e.g. R)")
    lab.add_argument("--object", dest="obj", default=None, help="object label of every motion (e.g. LO)")
    lab.add_argument(
        "--labels",
        default=None,
        help="labels file: JSON list / sidecar, or 'behaviour,object' lines, one per reach "
        "(returns of the hand are skipped first)",
    )
    lab.add_argument(
        "--labels-from-sim",
        nargs="?",
        const=DEFAULT_SIM_EVENTS_CHANNEL,
        default=None,
        metavar="CHANNEL",
        help="label from the simulator's trial events recorded in the log (the simulator publishes "
        "them only with --events-lcm-url set to the URL the logger records)",
    )
    chk = p.add_argument_group("hygiene")
    chk.add_argument(
        "--model",
        default=None,
        help="refuse behaviour labels this model folder does not know (default: those of the "
        "existing output folder, if any)",
    )
    chk.add_argument("--allow-new-labels", action="store_true", help="accept behaviours the model does not know")
    chk.add_argument(
        "--keep-truncated", action="store_true", help="keep motions that begin or end mid-motion (dropped by default)"
    )
    chk.add_argument(
        "--keep-returns",
        action="store_true",
        help="keep motions that end farther from the objects than they start (the hand going "
        "back to its start between reaches; skipped by default)",
    )
    chk.add_argument(
        "--keep-duplicates", action="store_true", help="keep trials that repeat an earlier one (dropped by default)"
    )
    chk.add_argument(
        "--duplicate-tol-mm",
        type=float,
        default=1000 * DEFAULT_DUPLICATE_TOL_M,
        help="largest frame-to-frame distance of a near-identical trial, mm (2)",
    )
    chk.add_argument(
        "--allow-truncated",
        action="store_true",
        help="convert the complete events of a log cut mid-event (refused by default)",
    )
    spl = p.add_argument_group("split")
    spl.add_argument(
        "--split",
        default="auto",
        choices=("auto",) + SPLITS + ("none",),
        help="auto (default): stratified by class over the folder; or one split for every new trial",
    )
    spl.add_argument(
        "--fractions",
        type=float,
        nargs=3,
        default=list(DEFAULT_FRACTIONS),
        metavar=("TRAIN", "VALIDATION", "TEST"),
        help="split fractions for auto (0.6 0.2 0.2)",
    )
    spl.add_argument("--seed", type=int, default=0, help="seed of the split draw (0)")
    p.add_argument("--speed-threshold", type=float, default=DEFAULT_SPEED_THRESHOLD, help="m/s (0.05)")
    p.add_argument("--min-rest", type=float, default=DEFAULT_MIN_REST_S, help="shortest rest between motions, s")
    p.add_argument("--min-motion", type=float, default=DEFAULT_MIN_MOTION_S, help="shortest motion, s")
    p.add_argument("--pad", type=float, default=DEFAULT_PAD_S, help="rest kept before / after each motion, s")
    p.add_argument(
        "--min-visible",
        type=float,
        default=DEFAULT_MIN_VISIBLE_FRACTION,
        help="skip motions with a smaller fraction of observed wrist frames",
    )
    p.add_argument("--rate", type=float, default=None, help="frame rate, Hz (default: estimated)")
    p.add_argument("--time", choices=("auto", "device", "host"), default="auto", help="time base of the trials")
    p.add_argument("--prefix", default=None, help="trial id prefix (default: the log's file stem)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace trials whose ids are already in the folder / write into a non-trial folder",
    )
    return p


def _warn(msg: str) -> None:
    print(f"lcm_log_to_trials: warning: {msg}", file=sys.stderr)


def _check_log(args) -> None:
    """Refuse a log cut mid-event or damaged, unless --allow-truncated (then warn)."""
    if not os.path.isfile(args.log):
        raise LogToolError(f"no LCM log at {args.log}")
    scan = scan_log(args.log)
    if scan.ok:
        return
    if not args.allow_truncated:
        raise LogToolError(f"{scan.describe()}; nothing written (--allow-truncated converts the complete events)")
    _warn(scan.describe() + "; converting the complete events (--allow-truncated)")


def _read_existing(args) -> TrialSet | None:
    from dmp_recognition.datasets.trials import read_trials

    out = Path(args.out)
    if (out / "manifest.json").is_file():
        return read_trials(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not args.force:
        raise LogToolError(f"{out} exists, is not empty and holds no trial manifest (use --force)")
    return None


def _labels(args, log: MarkerLog) -> tuple:
    given = [
        args.labels is not None,
        args.labels_from_sim is not None,
        args.behaviour is not None or args.obj is not None,
    ]
    if sum(given) > 1:
        raise LogToolError("give only one of --labels, --labels-from-sim, --behaviour/--object")
    labels = read_labels_file(args.labels) if args.labels else None
    events = read_sim_events(args.log, args.labels_from_sim) if args.labels_from_sim else None
    return labels, events


def _known_behaviours(args, existing: TrialSet | None) -> tuple:
    if args.allow_new_labels:
        return None, ""
    if args.model:
        return model_behaviours(args.model), f"the model {args.model}"
    if existing is not None and existing.behaviours:
        return list(existing.behaviours), f"the trial folder {args.out}"
    return None, ""


def _drop_truncated(args, ts: TrialSet, segments: list, grid_t0: float) -> tuple:
    keep_t, keep_s = [], []
    for tr, s in zip(ts.trials, segments):
        if s.truncated:
            what = {"start": "begins", "end": "ends", "start and end": "begins and ends"}[s.truncated]
            fate = "kept (--keep-truncated)" if args.keep_truncated else "dropped"
            _warn(
                f"{tr.trial_id} ({s.t_start - grid_t0:.2f} .. {s.t_stop - grid_t0:.2f} s) {what} mid-motion "
                f"({s.edge_speed:.2f} m/s at its edge, no rest observed): {fate}"
            )
            if not args.keep_truncated:
                continue
        keep_t.append(tr)
        keep_s.append(s)
    ts.trials = keep_t
    return ts, keep_s


def _drop_duplicates(args, ts: TrialSet, segments: list, existing: TrialSet | None) -> tuple:
    replaced = {n.trial_id for n in ts.trials} if args.force else set()
    old = [] if existing is None else [t for t in existing.trials if t.trial_id not in replaced]
    dups = {id(tr): (other, d) for tr, other, d in find_duplicates(ts.trials, old, args.duplicate_tol_mm / 1000)}
    keep_t, keep_s = [], []
    for tr, s in zip(ts.trials, segments):
        if id(tr) in dups:
            other, d = dups[id(tr)]
            fate = "kept (--keep-duplicates)" if args.keep_duplicates else "dropped"
            _warn(
                f"{tr.trial_id} repeats {other} (paths within {1000 * d:.2f} mm: the same motion recorded "
                f"twice?): {fate}"
            )
            if not args.keep_duplicates:
                continue
        keep_t.append(tr)
        keep_s.append(s)
    ts.trials = keep_t
    return ts, keep_s


def _convert(args, existing: TrialSet | None) -> tuple:
    log = read_marker_log(args.log, args.channel)
    if log.undecodable:
        _warn(f"{log.undecodable} events on {args.channel!r} did not decode as marker frames (damaged): skipped")
    labels, events = _labels(args, log)
    ts, segments, skipped = log_to_trials(
        log,
        wrist=args.wrist,
        objects=args.objects,
        labels=labels,
        behaviour=args.behaviour,
        obj=args.obj,
        split=None,
        id_prefix=args.prefix or Path(args.log).stem,
        sim_events=events,
        speed_threshold=args.speed_threshold,
        min_rest_s=args.min_rest,
        min_motion_s=args.min_motion,
        pad_s=args.pad,
        min_visible_fraction=args.min_visible,
        rate_hz=args.rate,
        time_source=args.time,
        skip_returns=not args.keep_returns,
    )
    known, source = _known_behaviours(args, existing)
    check_labels([tr.label for tr in ts.trials], known, source)
    return ts, segments, skipped


def _print_splits(table: dict, args) -> None:
    how = (
        "stratified by class, seed {}, fractions train {:g} / validation {:g} / test {:g}".format(
            args.seed, *args.fractions
        )
        if args.split == "auto"
        else f"every new trial: {args.split}"
    )
    print(f"split ({how}):")
    for (b, o), row in sorted(table.items(), key=lambda kv: (str(kv[0][0]), str(kv[0][1]))):
        counts = "  ".join(f"{k} {row[k]:3d}" for k in SPLITS)
        print(f"  {b} {o}: {counts}   (+{row['new']} new)")


def _split(args, ts: TrialSet, existing: TrialSet | None) -> dict:
    old = [] if existing is None else [t for t in existing.trials if t.trial_id not in {n.trial_id for n in ts.trials}]
    if args.split == "auto":
        return assign_splits(ts.trials, old, args.fractions, args.seed)
    for tr in ts.trials:
        tr.split = None if args.split == "none" else args.split
    table: dict = {}
    for tr in old + ts.trials:
        row = table.setdefault(tr.label, {**{k: 0 for k in SPLITS}, "new": 0})
        row[tr.split] = row.get(tr.split, 0) + 1
    for tr in ts.trials:
        table[tr.label]["new"] += 1
    return table


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/lcm_log_to_trials``; returns the exit code (0 written, 2 refused)."""
    args = build_parser().parse_args(argv)
    try:
        _check_log(args)
        existing = _read_existing(args)
        ts, segments, skipped = _convert(args, existing)
        t0 = min(s.t_start for s in segments + skipped)
        ts, segments = _drop_truncated(args, ts, segments, t0)
        ts, segments = _drop_duplicates(args, ts, segments, existing)
        table = _split(args, ts, existing)
        merged = merge_into_existing(args.out, ts, replace=args.force, old=existing) if existing else ts
        write_trials(args.out, merged)
    except (LogToolError, TrialFormatError) as exc:
        print(f"lcm_log_to_trials: {exc}", file=sys.stderr)
        return 2
    for tr, s in zip(ts.trials, segments):
        print(
            f"{tr.trial_id}: {s.t_start - t0:7.2f} .. {s.t_stop - t0:7.2f} s  label {tr.behaviour} {tr.object}  "
            f"{tr.split}"
        )
    for s in skipped:
        why = (
            "it ends farther from the objects than it starts (the hand going back)"
            if s.reason == "return"
            else f"only {100 * s.visible_fraction:.0f} % of the wrist frames observed"
        )
        print(f"skipped motion at {s.t_start - t0:7.2f} s: {why}")
    _print_splits(table, args)
    print(f"wrote {len(ts.trials)} trials ({ts.rate_hz:.4g} Hz) to {args.out}")
    return 0
