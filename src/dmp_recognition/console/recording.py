"""Recording a demonstration from the VZ4000 LCM stream: the next motion becomes one trial of the on-disk format.

Workflow (one recording at a time):

1. :class:`DemonstrationRecorder` subscribes to the driver's marker channel (its own LCM instance, so it works
   whether or not the ROS stack runs) and feeds every frame to a :class:`MotionCapture`;
2. :class:`MotionCapture` waits until the wrist rests (a motion already under way is not recorded), keeps
   ``pre_roll`` seconds of frames while waiting, detects the onset and the end of the next wrist motion online
   with the core's :class:`~dmp_recognition.recognition.episodes.MotionSegmenter` (speed threshold 0.05 m/s,
   rest duration), and keeps ``post_roll`` seconds after the end;
3. the frames are turned into a :class:`~dmp_recognition.mocap.logtools.MarkerLog` and converted with
   :func:`~dmp_recognition.mocap.logtools.log_to_trials` (the same offline segmentation by the speed threshold
   and padding as ``scripts/lcm_log_to_trials``); the segment matching the online motion is the trial;
4. :func:`append_trial` adds it to the trial folder (created when missing; the manifest's objects and rate must
   match) with a unique id, and the raw frames are kept as an LCM log under ``<folder>/raw/``.

Times are the frames' device times when finite (else host receive times), in seconds.
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from dmp_recognition.console.config import RecordingParameters, RecordingSection, RecordingSource
from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, read_trials, write_trials
from dmp_recognition.recognition.episodes import MotionSegmenter, SegmentEvent
from dmp_recognition.recognition.recognizer import FrameOrderError

LCM_POLL_S = 0.05  # longest select() wait of the receive loop (bounds the cancel latency)
STATUS_PERIOD_S = 0.1  # state updates while recording
RATE_TOLERANCE = 0.05  # relative difference of frame rates accepted when appending to a folder
DEFAULT_SPLIT_FRACTIONS = (0.6, 0.2, 0.2)  # train, validation, test shares aimed at per class


class RecordingError(RuntimeError):
    """A demonstration cannot be recorded or saved; the message says why and what to do."""


@dataclass
class RecorderSettings(RecordingParameters):
    """Everything a recording needs: the shared :class:`RecordingParameters` plus the resolved source."""

    wrist: str = "wrist"
    objects: list = field(default_factory=lambda: ["LO", "RO"])
    channel: str = "VZ4000_FRAMES"
    lcm_url: str | None = None

    @classmethod
    def from_config(cls, rec: RecordingSection, source: RecordingSource) -> RecorderSettings:
        """Settings from the ``recording`` section and its resolved source (URL, channel, markers)."""
        return cls(
            wrist=source.wrist,
            objects=list(source.objects),
            channel=source.channel,
            lcm_url=source.lcm_url,
            **{f.name: getattr(rec, f.name) for f in fields(RecordingParameters)},
        )


@dataclass
class _Row:
    utime: int
    device_time: float
    sequence: int
    positions: dict  # name -> (3,) or None (not visible)
    t: float
    data: bytes | None


def frame_time(utime: int, device_time: float) -> float:
    """Time of a frame, s: device time when finite, else host receive time."""
    return float(device_time) if math.isfinite(device_time) else utime * 1e-6


@dataclass
class CaptureResult:
    """A recorded demonstration: the trial, its frame rate (Hz) and the frames it came from."""

    trial: Trial
    rate_hz: float
    frames: int
    motion_duration: float
    rows: list


class MotionCapture:
    """Frames in, the next motion out (pure: no LCM, no threads).

    Phases: ``settling`` (until the wrist has rested below the speed threshold for ``rest_duration``: a motion
    already under way when the recording starts is not the next motion), ``waiting`` (for an onset; only
    ``pre_roll`` seconds kept), ``moving``, ``after`` (end seen, keeping ``post_roll`` seconds), ``complete``;
    ``failed`` with :attr:`error` set.

    Parameters
    ----------
    settings : RecorderSettings
    behaviour, obj : str
        Label of the demonstration (``obj`` must be one of ``settings.objects``).
    """

    def __init__(self, settings: RecorderSettings, behaviour: str, obj: str) -> None:
        if not behaviour or not obj:
            raise RecordingError("a recording needs a behaviour and an object label")
        if obj not in settings.objects:
            raise RecordingError(f"object {obj!r} is not an object marker ({', '.join(settings.objects)})")
        self.settings, self.behaviour, self.obj = settings, behaviour, obj
        s = settings
        self.segmenter = MotionSegmenter(
            speed_threshold=s.speed_threshold,
            confirm_frames=s.confirm_frames,
            rest_duration=s.rest_duration,
            velocity_window=s.velocity_window,
        )
        self.rows: deque = deque()
        self.phase = "settling"
        self._rest_since: float | None = None
        self._visible_run = 0
        self.error = ""
        self.onset_t: float | None = None
        self.end_t: float | None = None
        self.onset_utime = 0
        self.end_utime = 0
        self.frames_seen = 0
        self.wrist_seen = 0

    @property
    def speed(self) -> float:
        """Current wrist speed estimate, m/s."""
        return self.segmenter.speed

    def push(
        self, utime: int, device_time: float, sequence: int, names, positions, visible, data: bytes | None = None
    ) -> list:
        """Add one frame (positions (M, 3) m; ``visible`` (M,) bool). Returns the events (``onset``, ``end``,
        ``complete``, ``failed``) it caused."""
        if self.phase in ("complete", "failed"):
            return []
        t = frame_time(utime, device_time)
        pos = {}
        for n, p, v in zip(names, positions, visible):
            if n:
                pos[n] = np.asarray(p, dtype=float) if v and np.all(np.isfinite(p)) else None
        self.frames_seen += 1
        hand = pos.get(self.settings.wrist)
        if hand is not None:
            self.wrist_seen += 1
        events = []
        try:
            seg_events = self.segmenter.push(t, hand if hand is not None else np.full(3, np.nan))
        except FrameOrderError:
            # the stream went back in time (driver restarted, log replayed again): start over
            self.segmenter.reset()
            self.rows.clear()
            if self.phase not in ("settling", "waiting"):
                events.append("restart")
            self.phase, self.onset_t, self._rest_since, self._visible_run = "settling", None, None, 0
            seg_events = []
        self.rows.append(_Row(int(utime), float(device_time), int(sequence), pos, t, data))
        s = self.settings
        if self.phase == "settling":
            self._settle(t, hand, seg_events, events)
            seg_events = []
        for ev in seg_events:
            self._segment_event(ev, int(utime), events)
        if self.phase in ("settling", "waiting"):
            while self.rows and self.rows[0].t < t - s.pre_roll:
                self.rows.popleft()
        elif self.phase == "moving" and t - _set(self.onset_t) > s.max_motion:
            self.fail(
                f"the motion lasted more than {s.max_motion:g} s without a rest of {s.rest_duration:g} s "
                f"below {s.speed_threshold:g} m/s"
            )
            events.append("failed")
        if self.phase == "after" and t >= _set(self.end_t) + s.post_roll:
            self.phase = "complete"
            events.append("complete")
        return events

    def _segment_event(self, ev: SegmentEvent, utime: int, events: list) -> None:
        """A segmenter event: an onset while waiting starts the motion, an end while moving ends it (a motion
        shorter than ``min_motion`` seconds is a twitch: keep waiting)."""
        s = self.settings
        if ev.kind == "onset" and self.phase == "waiting":
            self.phase, self.onset_t = "moving", ev.t
            self.onset_utime = next((r.utime for r in reversed(self.rows) if r.t == ev.t), utime)
            events.append("onset")
        elif ev.kind == "end" and self.phase == "moving":
            if ev.t - s.rest_duration - _set(self.onset_t) < s.min_motion:
                self.phase, self.onset_t = "waiting", None  # a twitch: keep waiting
                events.append("too_short")
            else:
                self.phase, self.end_t, self.end_utime = "after", ev.t, utime
                events.append("end")

    def _settle(self, t: float, hand, seg_events: list, events: list) -> None:
        """Settling: wait for ``rest_duration`` of rest (a motion in progress must end first)."""
        s = self.settings
        if any(ev.kind == "end" for ev in seg_events):  # a motion under way ended at rest
            self.phase = "waiting"
            events.append("ready")
            return
        if self.segmenter.moving:
            self._rest_since = None
            return
        if hand is None:
            return
        self._visible_run += 1
        if self._visible_run < s.velocity_window or self.segmenter.speed > s.speed_threshold:
            self._rest_since = None  # no speed estimate yet, or moving (onset not confirmed yet)
            return
        self._rest_since = t if self._rest_since is None else self._rest_since
        if t - self._rest_since >= s.rest_duration:
            self.phase = "waiting"
            events.append("ready")

    def fail(self, message: str) -> None:
        """Give up with ``message``."""
        self.phase, self.error = "failed", message

    def marker_log(self, path: str = ""):
        """The kept frames as a :class:`~dmp_recognition.mocap.logtools.MarkerLog`."""
        from dmp_recognition.mocap.logtools import MarkerLog

        rows = list(self.rows)
        names = []
        for r in rows:
            names += [n for n in r.positions if n not in names]
        n = len(rows)
        positions = {name: np.full((n, 3), np.nan) for name in names}
        for i, r in enumerate(rows):
            for name, p in r.positions.items():
                if p is not None:
                    positions[name][i] = p
        return MarkerLog(
            utime=np.asarray([r.utime for r in rows], dtype=np.int64),
            device_time=np.asarray([r.device_time for r in rows], dtype=float),
            sequence=np.asarray([r.sequence for r in rows], dtype=np.int64),
            names=names,
            positions=positions,
            path=path,
            channel=self.settings.channel,
        )

    def result(self, source_name: str = "") -> CaptureResult:
        """The trial of the captured motion (call once :attr:`phase` is ``complete``).

        The kept frames are segmented again offline (:func:`~dmp_recognition.mocap.logtools.log_to_trials`); the
        segment overlapping the online motion most is kept.

        Raises
        ------
        RecordingError
            Not complete, or no motion / no visible object found offline.
        """
        from dmp_recognition.mocap.errors import LogToolError
        from dmp_recognition.mocap.logtools import log_to_trials

        if self.phase != "complete":
            why = f": {self.error}" if self.error else ""
            raise RecordingError(f"no complete motion recorded (phase {self.phase}{why})")
        s = self.settings
        log = self.marker_log(source_name)
        try:
            ts, segments, _skipped = log_to_trials(
                log,
                wrist=s.wrist,
                objects=s.objects,
                behaviour=self.behaviour,
                obj=self.obj,
                split=s.split,
                id_prefix="rec",
                speed_threshold=s.speed_threshold,
                min_rest_s=s.rest_duration,
                min_motion_s=s.min_motion,
                pad_s=s.pad,
            )
        except LogToolError as exc:
            raise RecordingError(f"the recorded frames give no trial: {exc}") from exc
        # the online onset / end on the time base log_to_trials used (device time, or host time when the device
        # time is missing anywhere)
        times = log.times("auto")
        last = len(times) - 1
        on = float(times[min(int(np.searchsorted(log.utime, self.onset_utime)), last)])
        off = float(times[min(int(np.searchsorted(log.utime, self.end_utime)), last)])
        off -= s.rest_duration
        best, best_score = 0, -math.inf
        for k in range(len(segments)):
            meta = ts.trials[k].meta
            a = meta["log_time_start"] + meta["motion_start_time"]
            b = meta["log_time_start"] + meta["motion_end_time"]
            score = min(b, off) - max(a, on)
            if score > best_score:
                best, best_score = k, score
        trial = ts.trials[best]
        trial.meta.update(
            {
                "recorded_by": "dmp_recognition.console",
                "online_onset_time": on - float(times[0]),
                "online_end_time": off - float(times[0]),
                "frames": len(self.rows),
            }
        )
        dur = trial.meta["motion_end_time"] - trial.meta["motion_start_time"]
        return CaptureResult(
            trial=trial, rate_hz=ts.rate_hz, frames=len(self.rows), motion_duration=float(dur), rows=list(self.rows)
        )


def _set(value: float | None) -> float:
    """``value``, which the current phase guarantees is set (seconds)."""
    assert value is not None
    return value


def unique_trial_id(existing: set, behaviour: str, obj: str, prefix: str = "rec") -> str:
    """``<prefix>_<behaviour>_<object>_<NNN>``, the first NNN not in ``existing``."""
    k = 1 + sum(1 for i in existing if i.startswith(f"{prefix}_{behaviour}_{obj}_"))
    while f"{prefix}_{behaviour}_{obj}_{k:03d}" in existing:
        k += 1
    return f"{prefix}_{behaviour}_{obj}_{k:03d}"


def append_trial(
    folder: str | os.PathLike,
    trial: Trial,
    rate_hz: float,
    objects: list,
    raw_log: bool = False,
    description: str = "demonstrations recorded with the operator console",
    split_fractions=DEFAULT_SPLIT_FRACTIONS,
    split_seed: int = 0,
    split_table: dict | None = None,
) -> tuple:
    """Add ``trial`` to the trial folder ``folder`` (created with a manifest when missing).

    The trial gets a unique id (:func:`unique_trial_id`). An existing folder must have the same dimension and
    objects and a frame rate within 5 %. With ``raw_log`` the trial's meta ``source_log`` names
    ``raw/<trial id>.lcmlog`` (written by the caller). A trial without a split gets train, validation or test
    (:func:`~dmp_recognition.mocap.logtools.assign_splits`: stratified by its (behaviour, object) class over the
    folder's trials that have a split, toward ``split_fractions``, reproducibly from ``split_seed`` and the
    folder's size); ``split_table``, when given, receives that class' counts afterwards
    (``{"train": n, "validation": n, "test": n}``).

    Returns
    -------
    trial_id : str
    count : int
        Trials in the folder afterwards.

    Raises
    ------
    RecordingError
        The folder is not a trial folder, or does not match the recording.
    """
    folder = Path(folder)
    if trial.behaviour is None or trial.object is None:
        raise RecordingError(f"trial {trial.trial_id} has no behaviour/object label: cannot name it in {folder}")
    if (folder / "manifest.json").exists():
        try:
            ts = read_trials(folder)
        except TrialFormatError as exc:
            raise RecordingError(f"cannot append to {folder}: {exc}") from exc
        if ts.dim != trial.dim:
            raise RecordingError(f"{folder} holds {ts.dim}-D trials; the recording is {trial.dim}-D")
        if set(ts.objects) != set(objects):
            raise RecordingError(
                f"{folder} has objects {ts.objects}; the recording has {list(objects)} (choose another folder)"
            )
        if abs(ts.rate_hz - rate_hz) > RATE_TOLERANCE * ts.rate_hz:
            raise RecordingError(f"{folder} is sampled at {ts.rate_hz:g} Hz; the recording at {rate_hz:g} Hz")
    elif folder.exists() and any(folder.iterdir()) and not (folder / "raw").is_dir():
        raise RecordingError(f"{folder} exists, is not empty and has no manifest.json: not a trial folder")
    else:
        ts = TrialSet(
            trials=[],
            objects=list(objects),
            behaviours=[],
            rate_hz=float(rate_hz),
            dim=trial.dim,
            description=description,
            generator={"name": "dmp_recognition.console.recording"},
        )
    trial.trial_id = unique_trial_id({t.trial_id for t in ts.trials}, trial.behaviour, trial.object)
    counts = _assign_split(trial, ts.trials, split_fractions, split_seed)
    if split_table is not None:
        split_table.clear()
        split_table.update(counts)
    if raw_log:
        trial.meta["source_log"] = raw_log_name(trial.trial_id)
    ts.trials.append(trial)
    if trial.behaviour not in ts.behaviours:
        ts.behaviours.append(trial.behaviour)
    try:
        write_trials(folder, ts)
    except (TrialFormatError, OSError) as exc:
        raise RecordingError(f"cannot write {folder}: {exc}") from exc
    return trial.trial_id, len(ts.trials)


def _assign_split(trial: Trial, existing: list, fractions, seed: int) -> dict:
    """Give ``trial`` a split when it has none (stratified, seeded: see :func:`append_trial`); returns its class'
    ``{"train": n, "validation": n, "test": n}`` over ``existing`` + ``trial``."""
    from dmp_recognition.mocap.errors import LogToolError
    from dmp_recognition.mocap.logtools import SPLITS, assign_splits

    if trial.split is None:
        try:
            assign_splits(
                [trial], [t for t in existing if t.split is not None], fractions, seed=int(seed) + len(existing)
            )
        except LogToolError as exc:
            raise RecordingError(str(exc)) from exc
    same = [t.split for t in [*existing, trial] if t.label == trial.label]
    return {k: same.count(k) for k in SPLITS}


def raw_log_name(trial_id: str) -> str:
    """Path of a trial's raw LCM log relative to its trial folder."""
    return f"raw/{trial_id}.lcmlog"


def write_raw_log(path: str | os.PathLike, channel: str, rows: list) -> int:
    """Write the encoded frames of ``rows`` to an LCM log at ``path``; returns the events written."""
    import lcm

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    log = lcm.EventLog(str(path), "w", overwrite=True)
    n = 0
    try:
        for r in rows:
            if r.data is not None:
                log.write_event(r.utime, channel, r.data)
                n += 1
    finally:
        log.close()
    return n


class DemonstrationRecorder:
    """Record the next motion from LCM into ``folder`` in a background thread (see the module docstring).

    Parameters
    ----------
    settings : RecorderSettings
    folder : str or Path
        Trial folder (appended to).
    behaviour, obj : str
        Label.
    state : ConsoleState, optional
        Receives progress (``update_recording``) and log lines.
    on_done : callable, optional
        ``on_done(recorder)`` when finished (success, failure or cancel), in the recorder thread.
    lcm_instance : lcm.LCM, optional
        Use this LCM object instead of opening ``settings.lcm_url`` (e.g. a ``memq://`` one in tests).
    clock : callable, optional (default: time.monotonic)
    """

    def __init__(
        self,
        settings: RecorderSettings,
        folder,
        behaviour: str,
        obj: str,
        state=None,
        on_done: Callable | None = None,
        lcm_instance=None,
        clock: Callable = time.monotonic,
    ) -> None:
        self.settings = settings
        self.folder = Path(folder)
        self.capture = MotionCapture(settings, behaviour, obj)
        self.state, self.on_done, self.clock = state, on_done, clock
        self._lc = lcm_instance
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="console recorder", daemon=True)
        self.result: CaptureResult | None = None
        self.trial_id = ""
        self.count = 0
        self.error = ""
        self.outcome = ""  # done | failed | cancelled
        self.finished = threading.Event()
        self._subscription = None
        self._bad = 0
        self._last_frame: float | None = None

    @property
    def running(self) -> bool:
        """True until the recording finished."""
        return not self.finished.is_set()

    def _update(self, **fields) -> None:
        if self.state is not None:
            self.state.update_recording(**fields)

    def _log(self, level: str, text: str) -> None:
        if self.state is not None:
            self.state.log(level, "record", text)

    def start(self) -> DemonstrationRecorder:
        """Open LCM and start the thread.

        Raises
        ------
        RecordingError
            LCM cannot be opened (the message includes the multicast route fix).
        """
        from dmp_recognition.mocap.errors import LcmOpenError
        from dmp_recognition.mocap.lcm_io import open_lcm

        if self._lc is None:
            try:
                self._lc = open_lcm(self.settings.lcm_url)
            except LcmOpenError as exc:
                raise RecordingError(str(exc)) from exc
        self._subscription = self._lc.subscribe(self.settings.channel, self._handler)
        c = self.capture
        self._update(
            phase="settling",
            behaviour=c.behaviour,
            object=c.obj,
            folder=str(self.folder),
            frames=0,
            speed=0.0,
            message=f"waiting for the hand to rest, then for the next motion on "
            f"{self.settings.channel} ({self.settings.lcm_url or 'LCM default URL'})",
        )
        self._log(
            "info",
            f"recording {c.behaviour} on {c.obj}: after a rest, the next motion (speed above "
            f"{self.settings.speed_threshold:g} m/s) on LCM {self.settings.channel} "
            f"({self.settings.lcm_url or 'LCM default URL'})",
        )
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Stop without saving."""
        self._stop.set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for the end of the recording; True when it ended."""
        return self.finished.wait(timeout_s)

    def _handler(self, _channel: str, data: bytes) -> None:
        from dmp_recognition_lcm import marker_frame_t

        try:
            m = marker_frame_t.decode(data)
        except ValueError:
            self._bad += 1
            return
        self._last_frame = self.clock()
        pos = np.asarray(m.position, dtype=float).reshape(-1, 3) if m.num_markers else np.zeros((0, 3))
        for ev in self.capture.push(m.utime, m.device_time, m.sequence, list(m.name), pos, list(m.visible), data):
            if ev == "ready":
                self._update(phase="waiting", message="hand at rest: waiting for the next motion")
            elif ev == "onset":
                self._update(phase="moving", message="motion started")
                self._log("info", "motion onset detected: recording")
            elif ev == "end":
                self._update(phase="moving", message="rest: motion ended")
            elif ev == "too_short":
                self._log("warn", f"motion shorter than {self.settings.min_motion:g} s ignored; waiting again")
                self._update(phase="waiting", message="waiting for the next motion")
            elif ev == "restart":
                self._log("warn", "marker stream went back in time: recording restarted")

    def _run(self) -> None:
        s, c = self.settings, self.capture
        started = self.clock()
        warned_no_frames = False
        last_status = 0.0
        fd = self._lc.fileno()
        try:
            while not self._stop.is_set() and c.phase not in ("complete", "failed"):
                r, _, _ = select.select([fd], [], [], LCM_POLL_S)
                if r:
                    self._lc.handle()
                now = self.clock()
                warned_no_frames = self._check_frames_arrive(now, started, warned_no_frames)
                if c.phase in ("settling", "waiting") and now - started > s.wait_timeout:
                    self._fail_wait_timeout()
                if now - last_status >= STATUS_PERIOD_S:
                    last_status = now
                    self._update(frames=c.frames_seen, speed=c.speed)
            if self._stop.is_set() and c.phase != "complete":
                self.outcome = "cancelled"
                self._update(phase="cancelled", message="recording cancelled")
                self._log("warn", "recording cancelled")
                return
            if c.phase == "failed":
                raise RecordingError(c.error)
            self._save()
        except RecordingError as exc:
            self.outcome, self.error = "failed", str(exc)
            self._update(phase="failed", message=str(exc))
            self._log("error", f"recording failed: {exc}")
        except Exception as exc:  # noqa: BLE001 - reported to the operator instead of dying silently in a thread
            self.outcome, self.error = "failed", f"{type(exc).__name__}: {exc}"
            self._update(phase="failed", message=self.error)
            self._log("error", f"recording failed: {self.error}")
        finally:
            try:
                if self._subscription is not None:
                    self._lc.unsubscribe(self._subscription)
            except Exception:  # noqa: BLE001, S110 - closing a subscription of a dead LCM is not worth a message
                pass
            self.finished.set()
            if self.on_done is not None:
                self.on_done(self)

    def _check_frames_arrive(self, now: float, started: float, warned: bool) -> bool:
        """Warn once when no frame came for ``no_frames_timeout`` seconds (and once when they come back);
        returns whether the warning is in force."""
        s = self.settings
        silent = now - (self._last_frame if self._last_frame is not None else started)
        if silent > s.no_frames_timeout and not warned:
            msg = (
                f"no marker frames on {s.channel} ({s.lcm_url or 'LCM default URL'}) for "
                f"{silent:.1f} s: is the VZ4000 driver running?"
            )
            self._log("warn", msg)
            self._update(message=msg)
            return True
        if silent <= s.no_frames_timeout and warned:
            self._log("ok", "marker frames arriving")
            return False
        return warned

    def _fail_wait_timeout(self) -> None:
        """The capture waited ``wait_timeout`` seconds for a rest or a motion: fail it, saying what was missing."""
        s, c = self.settings, self.capture
        if c.wrist_seen == 0:
            c.fail(f"no frame with the wrist marker {s.wrist!r} within {s.wait_timeout:g} s")
        elif c.phase == "settling":
            c.fail(f"the hand did not rest for {s.rest_duration:g} s within {s.wait_timeout:g} s")
        else:
            c.fail(f"no motion within {s.wait_timeout:g} s")

    def _save(self) -> None:
        s, c = self.settings, self.capture
        self._update(phase="saving", message="segmenting and saving")
        self.result = c.result()
        trial = self.result.trial
        counts: dict = {}
        self.trial_id, self.count = append_trial(
            self.folder,
            trial,
            self.result.rate_hz,
            s.objects,
            raw_log=s.keep_raw_log,
            split_fractions=s.split_fractions,
            split_seed=s.split_seed,
            split_table=counts,
        )
        if s.keep_raw_log:
            write_raw_log(self.folder / raw_log_name(self.trial_id), s.channel, self.result.rows)
        self.outcome = "done"
        msg = (
            f"trial {self.trial_id}: {self.result.motion_duration:.2f} s motion, {trial.t.shape[0]} frames -> "
            f"{self.folder} ({self.count} trials)"
        )
        self._update(phase="done", message=msg, trials=self.count, last_trial=self.trial_id)
        self._log("ok", f"recorded {msg}")
        how = "assigned (stratified, seeded)" if s.split is None else "from recording.split"
        self._log(
            "info",
            f"trial {self.trial_id} split: {trial.split} ({how}); {trial.behaviour} on {trial.object}: "
            + ", ".join(f"{k} {n}" for k, n in counts.items()),
        )
