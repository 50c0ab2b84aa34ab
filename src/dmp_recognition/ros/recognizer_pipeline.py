"""What the recognizer node does with each LCM marker frame, without ROS: decode, check, extract the wrist and
the objects, run :class:`~dmp_recognition.recognition.episodes.EpisodeRunner`, and count every kind of bad input.

:class:`RecognizerPipeline` is driven by one thread (the node's recognizer thread) through :meth:`process`;
services call :meth:`reset`, :meth:`set_threshold` and :meth:`set_library` from other threads (a lock makes
each call wait at most for the frame in progress). It returns a :class:`FrameOutput` per message, which
:mod:`dmp_recognition.ros.recognizer_messages` turns into ROS messages.

Rules applied to every frame, in order (each counted in :class:`PipelineCounters`):

1. **Decode** the ``marker_frame_t``; a message that does not decode is counted (``undecodable``) and dropped.
2. **Sequence**: a jump in the driver's sequence number counts the missing frames (``sequence_gaps``); a
   backward jump is a restarted driver (``sequence_restarts``).
3. **Time** (``input.time_source``): device time, host time, or device time when finite. A frame without a
   usable time is dropped (``invalid_time``). A frame older than the previous one by more than
   ``input.time_reset_threshold`` is a restarted stream: the episode logic starts afresh (``time_resets``);
   a smaller backward step is an out-of-order frame, dropped (``out_of_order``); a frame with the same time as
   the previous one is a duplicate, dropped (``duplicates``). A frame newer than the previous one by more than
   ``input.max_frame_gap`` is a jump forward in time: an episode in progress ends there, the motion history
   restarts (``time_jumps``); a frame closer than ``gates.min_frame_interval`` to the previous one is an
   implausible frame rate, dropped (``implausible_interval``). No frame time ever extends a rollout beyond the
   episode limit (``segmentation.max_episode_duration``: the episode ends first).
4. **Markers**: the wrist marker gives the hand position, NaN when it is occluded (``wrist_occluded``), absent
   from the frame (``wrist_missing``) or visible with a non-finite position (``nan_positions``); the EpisodeRunner
   skips such frames. Each object marker updates the object's position when visible; an occluded or absent
   object keeps its last position for ``input.object_hold`` seconds (``object_occluded`` / ``object_missing``
   per object). Markers that are neither (unconfigured ones, other names) are counted
   (``unknown_marker_frames``, names in :attr:`RecognizerPipeline.unknown_markers`).
   **Plausibility gates** (``gates``): a wrist or object position outside the workspace box is ignored
   (``outside_workspace`` / ``object_outside_workspace``); a wrist position that implies a speed above
   ``gates.max_speed`` or an acceleration above ``gates.max_acceleration`` from the last accepted ones is
   ignored (``implausible_speed`` / ``implausible_acceleration``). An ignored wrist is a frame without a hand
   position (it never starts, extends or decides an episode); an ignored object keeps its last accepted position.
   A decision whose object position is outside the workspace is never published (``decisions_refused``; the
   gates make it impossible, this is the last line of defence).
5. **Track loss** (``segmentation.track_loss_reset``): while idle, a wrist that reappears after a longer
   invisibility starts a fresh motion history (``track_loss_resets``).
6. **Episode logic**: ``EpisodeRunner.push(t, wrist, objects)``. Objects without a known position are left out
   of the hypotheses of an episode that starts then (``onsets_missing_objects``); an episode that cannot start
   (no object known at all) is counted (``episode_errors``) and the runner is reset.

An episode that ends (rest, maximum duration) without a decision is flagged once (``FrameOutput.ended_undecided``,
counter ``undecided``); the ``REJECTED`` state of ``RecognitionSignals`` is left to modes with a reject option
(during the motion) or a rest check (on the frame that ends the episode: ``FrameOutput.ended_rejected``, counter
``ended_rejected``; a decision taken in that episode is retracted).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition.mocap.lcm_io import decode_marker_frame
from dmp_recognition.mocap.processing import STATUS_MISSING, MarkerFrame
from dmp_recognition.recognition.episodes import IDLE, OBSERVING, EpisodeRunner, MotionSegmenter
from dmp_recognition.recognition.recognizer import Decision, RecognitionState, RecognizerInputError
from dmp_recognition.recognition.rollout_policies import RolloutLimitError
from dmp_recognition.ros.params import RecognizerParams

MAX_UNKNOWN_NAMES = 20  # distinct unknown marker names remembered for the diagnostics
MAX_STAMP_US = (2**32 - 1) * 1_000_000  # a ROS time holds unsigned 32-bit seconds


@dataclass
class PipelineCounters:
    """Totals since start-up (frames unless stated)."""

    messages: int = 0
    undecodable: int = 0
    frames: int = 0
    processed: int = 0
    invalid_time: int = 0
    out_of_order: int = 0
    duplicates: int = 0
    time_resets: int = 0
    sequence_gaps: int = 0
    sequence_restarts: int = 0
    wrist_occluded: int = 0
    wrist_missing: int = 0
    nan_positions: int = 0
    unknown_marker_frames: int = 0
    object_occluded: dict = field(default_factory=dict)
    object_missing: dict = field(default_factory=dict)
    onsets_missing_objects: int = 0
    episode_errors: int = 0
    track_loss_resets: int = 0
    episodes: int = 0
    decisions: int = 0
    undecided: int = 0
    ended_rejected: int = 0  # episodes the recognizer rejected when they ended (rest check)
    resets: int = 0
    internal_errors: int = 0
    time_jumps: int = 0  # frames that jumped forward by more than input.max_frame_gap
    episodes_ended_by_time_jump: int = 0
    implausible_interval: int = 0  # frames closer than gates.min_frame_interval to the previous one (dropped)
    outside_workspace: int = 0  # wrist positions outside the workspace box (ignored)
    object_outside_workspace: int = 0  # object positions outside the workspace box (ignored)
    implausible_speed: int = 0  # wrist positions implying a speed above gates.max_speed (ignored)
    implausible_acceleration: int = 0  # wrist positions implying an acceleration above gates.max_acceleration
    decisions_refused: int = 0  # decisions not published: object position outside the workspace

    def copy(self) -> PipelineCounters:
        """A snapshot (dicts copied)."""
        c = PipelineCounters(**{k: v for k, v in self.__dict__.items()})
        c.object_occluded = dict(self.object_occluded)
        c.object_missing = dict(self.object_missing)
        return c


@dataclass
class FrameOutput:
    """Result of one LCM message.

    Attributes
    ----------
    frame : MarkerFrame or None
        The decoded frame (None when undecodable); bridged as ``~marker_frames``.
    receive_time : float
        Node wall-clock time of reception, s since the epoch.
    stamp_us : int
        Header stamp of everything published for this frame, microseconds since the epoch.
    world_frame : str
        TF parent / header frame id.
    processed : bool
        False when the frame was dropped before the episode logic (``drop_reason`` says why).
    t : float
        Time of the frame on the episode time base, s.
    wrist : array (3,) or None
        Visible wrist position, metres.
    objects : dict of str to array (3,)
        Known object positions (held when occluded), metres.
    phase : str
        ``idle``, ``observing`` or ``decided`` after this frame.
    episode : int
        Episode counter.
    state : RecognitionState or None
        Recognizer state of the episode (None when idle).
    decision : Decision or None
        The episode's decision, only on the frame that made it.
    decision_stamp_us : int
        Stamp of the deciding frame, microseconds.
    events : list
        Segmenter events of this frame (onset / end) plus ``"reset"`` kinds from the rules above.
    ended_undecided : bool
        The episode ended at this frame without a decision.
    ended_rejected : bool
        The episode ended at this frame and its end-of-motion check (rest check) said "no known action"; a
        decision taken earlier in it is retracted.
    final_state : RecognitionState or None
        When an episode ended at this frame: its last state (after its end-of-motion checks).
    """

    frame: MarkerFrame | None
    receive_time: float
    stamp_us: int = 0
    world_frame: str = "world"
    processed: bool = False
    drop_reason: str = ""
    t: float = math.nan
    wrist: np.ndarray | None = None
    objects: dict = field(default_factory=dict)
    phase: str = IDLE
    episode: int = 0
    state: RecognitionState | None = None
    decision: Decision | None = None
    decision_stamp_us: int = 0
    events: list = field(default_factory=list)
    ended_undecided: bool = False
    ended_rejected: bool = False
    final_state: RecognitionState | None = None


class RecognizerPipeline:
    """Frames in, episode states and decisions out (see the module docstring).

    Parameters
    ----------
    params : RecognizerParams
    library : BehaviourLibrary
        Fitted, 3-D.
    factory : callable
        ``factory(mode, library, threshold=..., rate_hz=..., rollout_horizon=...) -> OnlineRecognizer``
        (:func:`dmp_recognition.ros.recognizer_node.make_recognizer`).
    clock : callable, optional (default: time.time)
        Wall clock, s.
    """

    def __init__(self, params: RecognizerParams, library, factory: Callable, clock: Callable = time.time) -> None:
        self.params = params
        self.factory = factory
        self.clock = clock
        self.library = library
        self.threshold = params.upsilon
        s = params.segmentation
        self.runner = EpisodeRunner(
            self._build(library, self.threshold),
            MotionSegmenter(
                speed_threshold=s.speed_threshold,
                confirm_frames=s.confirm_frames,
                rest_duration=s.rest_duration,
                velocity_window=s.velocity_window,
            ),
            max_episode_duration=s.max_episode_duration,
        )
        self.counters = PipelineCounters(
            object_occluded={o: 0 for o in params.objects}, object_missing={o: 0 for o in params.objects}
        )
        self.unknown_markers: list = []
        self.last_error = ""
        self.last_decision: Decision | None = None
        self.model_path = str(params.model_folder)
        self._lock = threading.RLock()
        self._pending: tuple | None = None
        self.observed_path: deque = deque(maxlen=params.output.path_points)
        g = params.gates
        self._ws_min = np.asarray(g.workspace_min, dtype=float)
        self._ws_max = np.asarray(g.workspace_max, dtype=float)
        self._clear_stream()

    # ------------------------------------------------------------------ configuration
    def _build(self, library, threshold: float, configuration: tuple | None = None):
        """The recognizer of the node's mode (or of ``configuration`` = (mode, mode_params)) on ``library``."""
        mode, mode_params = configuration or (self.params.mode, self.params.mode_params)
        return self.factory(
            mode,
            library,
            threshold=threshold,
            rate_hz=self.params.rollout_rate_hz,
            rollout_horizon=self.params.rollout_horizon,
            mode_params=mode_params,
        )

    def _clear_stream(self) -> None:
        self._last_t: float | None = None
        self._wrist_ref: list = []  # (t, position) of the last accepted wrist positions (speed gates)
        self._last_seq: int | None = None
        self._last_visible_t: float | None = None
        self._held: dict = {}
        self._episode_state: RecognitionState | None = None

    @property
    def phase(self) -> str:
        """Phase of the episode logic now (idle / observing / decided)."""
        return self.runner.phase

    @property
    def labels(self) -> list:
        """(behaviour, object) of the hypotheses of the current or last episode ([] before the first)."""
        st = self._episode_state
        return list(st.labels) if st is not None else []

    def set_threshold(self, threshold: float) -> bool:
        """New Upsilon (>= 1, inf = never decide); applied now when idle, else when the episode ends.

        Returns True when applied at once. Raises RecognizerInputError for an invalid value.
        """
        threshold = float(threshold)
        if math.isnan(threshold) or threshold < 1.0:
            raise RecognizerInputError(f"threshold (Upsilon) must be >= 1, got {threshold}")
        with self._lock:
            if self._pending is not None:
                lib, _thr, path, conf = self._pending
                self._build(lib, threshold, conf)
                return self._request(lib, threshold, path, conf)
            return self._request(self.library, threshold, self.model_path)

    def set_library(self, library, path: str) -> bool:
        """Swap the behaviour library (already loaded from ``path``); applied now when idle, else at episode end.

        Raises RecognizerInputError when the library is not 3-D (the mocap frames are).
        """
        if getattr(library, "dim_", None) != 3:
            raise RecognizerInputError(f"model {path} is {getattr(library, 'dim_', '?')}-D; the marker frames are 3-D")
        with self._lock:
            thr, conf = (self._pending[1], self._pending[3]) if self._pending is not None else (self.threshold, None)
            # build now: an invalid combination fails in the caller's thread, not in the recognizer thread
            self._build(library, thr, conf)
            return self._request(library, thr, path, conf)

    def set_configuration(self, library, path: str, mode: str, threshold: float, mode_params: dict) -> bool:
        """Swap library, mode, Upsilon and mode parameters together (a deployed model folder's configuration);
        applied now when idle, else when the episode ends. Returns True when applied at once.

        Raises RecognizerInputError (library not 3-D, Upsilon < 1) or the factory's error for a configuration
        that cannot be built; the configuration in force is then kept.
        """
        if getattr(library, "dim_", None) != 3:
            raise RecognizerInputError(f"model {path} is {getattr(library, 'dim_', '?')}-D; the marker frames are 3-D")
        threshold = float(threshold)
        if math.isnan(threshold) or threshold < 1.0:
            raise RecognizerInputError(f"threshold (Upsilon) must be >= 1, got {threshold}")
        conf = (str(mode), dict(mode_params))
        with self._lock:
            self._build(library, threshold, conf)
            return self._request(library, threshold, path, conf)

    def _request(self, library, threshold: float, path: str, configuration: tuple | None = None) -> bool:
        self._pending = (library, threshold, path, configuration)
        if self.runner.phase == IDLE:
            self._apply_pending()
            return True
        return False

    def _apply_pending(self) -> None:
        if self._pending is None:
            return
        library, threshold, path, conf = self._pending
        self._pending = None
        self.runner.recognizer = self._build(library, threshold, conf)
        if conf is not None:
            self.params.mode, self.params.mode_params = conf
        self.library, self.threshold, self.model_path = library, threshold, path

    @property
    def pending_change(self) -> bool:
        """True while a threshold / model change waits for the end of the episode."""
        return self._pending is not None

    def note_error(self, text: str) -> None:
        """Count an unexpected failure of the node around the pipeline (kept running, shown in diagnostics)."""
        with self._lock:
            self.counters.internal_errors += 1
            self.last_error = text

    def reset(self) -> str:
        """End any episode and forget the motion history (the reset service). Returns a description."""
        with self._lock:
            phase, ep = self.runner.phase, self.runner.episode
            self.runner.reset()
            self.counters.resets += 1
            self._last_visible_t = None
            self._apply_pending()
            if phase == IDLE:
                return f"idle (episode {ep} had ended); motion history cleared"
            return f"episode {ep} ended by reset ({phase})"

    # ------------------------------------------------------------------ frames
    def frame_time(self, frame: MarkerFrame) -> float:
        """Time of ``frame`` on the episode time base (s), NaN when unusable."""
        src = self.params.input.time_source
        host = frame.utime * 1e-6 if frame.utime > 0 else math.nan
        if src == "host":
            return host
        dev = float(frame.device_time)
        if src == "device":
            return dev if math.isfinite(dev) else math.nan
        return dev if math.isfinite(dev) else host

    def process(self, data: bytes, receive_time: float | None = None) -> FrameOutput:
        """Process one encoded ``marker_frame_t`` received at ``receive_time`` (s, wall clock)."""
        rt = self.clock() if receive_time is None else float(receive_time)
        with self._lock:
            c = self.counters
            c.messages += 1
            try:
                frame = decode_marker_frame(data)
            except Exception as exc:  # noqa: BLE001 - any decoding failure of foreign bytes is counted, not fatal
                c.undecodable += 1
                self.last_error = f"undecodable marker_frame_t ({type(exc).__name__}: {exc})"
                return FrameOutput(frame=None, receive_time=rt, stamp_us=int(rt * 1e6), drop_reason="undecodable")
            return self._process_frame(frame, rt)

    def process_frame(self, frame: MarkerFrame, receive_time: float | None = None) -> FrameOutput:
        """Process an already decoded frame (tests, in-process use)."""
        rt = self.clock() if receive_time is None else float(receive_time)
        with self._lock:
            self.counters.messages += 1
            return self._process_frame(frame, rt)

    def _stamp_us(self, frame: MarkerFrame, rt: float) -> int:
        """Header stamp, microseconds: the driver's utime when asked for and representable as a ROS time (before
        2106), else the receive time."""
        if self.params.output.stamp_source == "host" and 0 < frame.utime < MAX_STAMP_US:
            return int(frame.utime)
        return int(rt * 1e6)

    def _process_frame(self, frame: MarkerFrame, rt: float) -> FrameOutput:
        c = self.counters
        c.frames += 1
        out = FrameOutput(
            frame=frame,
            receive_time=rt,
            stamp_us=self._stamp_us(frame, rt),
            world_frame=self.params.frames.world or frame.frame_id or "world",
        )
        out.episode = self.runner.episode
        # 2. sequence
        seq = int(frame.sequence)
        self._sequence(seq)
        # 3. time
        t = self.frame_time(frame)
        out.t = t
        reason = self._time_rules(t, seq, out)
        if reason:
            out.drop_reason = reason
            return self._idle_output(out)
        # 4. markers
        wrist = self._markers(frame, t, out)
        # 5. track loss
        if wrist is not None:
            tl = self.params.segmentation.track_loss_reset
            if (
                tl is not None
                and self._last_visible_t is not None
                and t - self._last_visible_t > tl
                and self.runner.phase == IDLE
            ):
                self.runner.reset()
                c.track_loss_resets += 1
                self._wrist_ref = self._wrist_ref[-1:]
                out.events.append("track_loss_reset")
            self._last_visible_t = t
        out.wrist = wrist
        out.objects = {o: p.copy() for o, p in self._objects_now(t).items()}
        # 6. episode logic
        c.processed += 1
        out.processed = True
        self._step(out, t, wrist)
        return out

    def _sequence(self, seq: int) -> None:
        c = self.counters
        if self._last_seq is not None:
            if seq > self._last_seq + 1:
                c.sequence_gaps += seq - self._last_seq - 1
            elif seq <= self._last_seq:
                c.sequence_restarts += 1
        self._last_seq = seq

    def _time_rules(self, t: float, seq: int, out: FrameOutput) -> str:
        """Rule 3 of the module docstring; returns the reason to drop the frame ("" = keep it). Updates the time
        of the last frame for every frame kept or dropped as too close to the previous one."""
        c = self.counters
        if not math.isfinite(t):
            c.invalid_time += 1
            return "invalid_time"
        last = self._last_t
        if last is not None:
            if t < last - self.params.input.time_reset_threshold:
                c.time_resets += 1
                self.runner.reset()
                self._clear_stream()
                self._last_seq = seq
                out.events.append("time_reset")
            elif t < last:
                c.out_of_order += 1
                return "out_of_order"
            elif t == last:
                c.duplicates += 1
                return "duplicate"
            elif not self._time_jump(t, last, out) and t - last < self._frame_interval_floor():
                c.implausible_interval += 1
                self._last_t = t
                return "implausible_interval"
        self._last_t = t
        return ""

    def _frame_interval_floor(self) -> float:
        """``gates.min_frame_interval`` in force, s (automatic: from ``input.expected_rate_hz``)."""
        return self.params.gates.frame_interval_floor(self.params.input.expected_rate_hz)

    def _time_jump(self, t: float, last: float, out: FrameOutput) -> bool:
        """A jump forward from ``last`` to ``t`` (s) by more than ``input.max_frame_gap``: end the episode,
        restart the motion history."""
        gap = self.params.input.max_frame_gap
        if gap is None or t - last <= gap:
            return False
        c = self.counters
        c.time_jumps += 1
        out.events.append("time_jump")
        if self.runner.phase != IDLE:
            c.episodes_ended_by_time_jump += 1
            self.last_error = (
                f"episode {self.runner.episode} ended by a jump of {t - last:.6g} s "
                f"forward in time (more than ~input/max_frame_gap {gap:g} s)"
            )
            if self.runner.phase == OBSERVING:
                c.undecided += 1
                out.ended_undecided, out.final_state = True, self._episode_state
        self.runner.reset()
        self._wrist_ref = []
        self._last_visible_t = None
        self._apply_pending()
        return True

    def inside_workspace(self, position: np.ndarray) -> bool:
        """True when ``position`` (metres, world frame) is finite and inside the configured workspace box."""
        p = np.asarray(position, dtype=float)
        # NaN compares False: a non-finite position is outside
        return p.shape == (3,) and bool(((p >= self._ws_min) & (p <= self._ws_max)).all())

    def _gate_wrist(self, t: float, pos: np.ndarray) -> bool:
        """Plausibility of a visible, finite wrist position at time ``t``; counts and returns False if not."""
        c, g = self.counters, self.params.gates
        if not self.inside_workspace(pos):
            c.outside_workspace += 1
            return False
        ref = [r for r in self._wrist_ref if t - r[0] <= g.reference_timeout]
        if ref:
            t1, x1 = ref[-1]
            v = (pos - x1) / (t - t1)
            if float(np.linalg.norm(v)) > g.max_speed:
                c.implausible_speed += 1
                return False
            if len(ref) >= 2:
                t0, x0 = ref[-2]
                a = (v - (x1 - x0) / (t1 - t0)) / (0.5 * (t - t0))
                if float(np.linalg.norm(a)) > g.max_acceleration:
                    c.implausible_acceleration += 1
                    return False
        self._wrist_ref = ref[-1:] + [(t, pos)]
        return True

    def _markers(self, frame: MarkerFrame, t: float, out: FrameOutput) -> np.ndarray | None:
        c = self.counters
        p = self.params
        wrist = None
        index = {name: k for k, name in enumerate(frame.names) if name}
        k = index.get(p.wrist_marker)
        if k is None or int(frame.status[k]) == STATUS_MISSING:
            c.wrist_missing += 1
        elif not bool(frame.visible[k]):
            c.wrist_occluded += 1
        else:
            pos = np.asarray(frame.position[k], dtype=float)
            if not np.all(np.isfinite(pos)):
                c.nan_positions += 1
            elif self._gate_wrist(t, pos):
                wrist = pos.copy()
        for obj, marker in p.objects.items():
            k = index.get(marker)
            if k is None or int(frame.status[k]) == STATUS_MISSING:
                c.object_missing[obj] += 1
                continue
            pos = np.asarray(frame.position[k], dtype=float)
            if not bool(frame.visible[k]):
                c.object_occluded[obj] += 1
            elif not np.all(np.isfinite(pos)):
                c.nan_positions += 1
            elif not self.inside_workspace(pos):
                c.object_outside_workspace += 1
            else:
                self._held[obj] = (t, pos.copy())
        known = {p.wrist_marker, *p.objects.values()}
        unknown = [
            name or f"{int(frame.tcm_id[k])}:{int(frame.led_id[k])}"
            for k, name in enumerate(frame.names)
            if name not in known
        ]
        if unknown:
            c.unknown_marker_frames += 1
            for name in unknown:
                if name not in self.unknown_markers and len(self.unknown_markers) < MAX_UNKNOWN_NAMES:
                    self.unknown_markers.append(name)
        return wrist

    def _objects_now(self, t: float) -> dict:
        hold = self.params.input.object_hold
        out = {}
        for obj in self.params.objects:
            seen = self._held.get(obj)
            if seen is not None and t - seen[0] <= hold:
                out[obj] = seen[1]
        return out

    def _step(self, out: FrameOutput, t: float, wrist: np.ndarray | None) -> None:
        c = self.counters
        prev_phase = self.runner.phase
        hand = wrist if wrist is not None else np.full(3, np.nan)
        try:
            upd = self.runner.push(t, hand, out.objects)
        except (RecognizerInputError, RolloutLimitError) as exc:
            c.episode_errors += 1
            what = "failed" if isinstance(exc, RolloutLimitError) else "could not start"
            self.last_error = f"episode at t={t:.3f} s {what}: {exc}"
            self.runner.reset()
            out.events.append("episode_error")
            out.phase, out.episode = IDLE, self.runner.episode
            return
        out.events.extend(ev.kind for ev in upd.events)
        out.episode = upd.episode
        onset = any(ev.kind == "onset" for ev in upd.events)
        ended = any(ev.kind == "end" for ev in upd.events)
        if onset:
            c.episodes += 1
            self.observed_path.clear()
            if len(out.objects) < len(self.params.objects):
                c.onsets_missing_objects += 1
                missing = sorted(set(self.params.objects) - set(out.objects))
                self.last_error = f"episode {upd.episode} started without objects {missing} (no known position)"
        if upd.state is not None:
            self._episode_state = upd.state
            if wrist is not None:
                self.observed_path.append(wrist.copy())
        if upd.final_state is not None:
            self._episode_state = out.final_state = upd.final_state
            if upd.ended_rejected:
                c.ended_rejected += 1
                out.ended_rejected = True
                self.last_error = (
                    f"episode {upd.episode} ended rejected: no known action "
                    f"({upd.final_state.reject_reason or 'reject option'})"
                )
        if ended and prev_phase == OBSERVING and upd.new_decision is None and not onset:
            c.undecided += 1
            out.ended_undecided, out.final_state = True, self._episode_state
        out.phase, out.state = upd.phase, upd.state
        if upd.new_decision is not None and not self.inside_workspace(upd.new_decision.object_position):
            c.decisions_refused += 1
            self.last_error = (
                f"episode {upd.episode}: decision on {upd.new_decision.object} refused, its position "
                f"{upd.new_decision.object_position} is outside the workspace"
            )
        elif upd.new_decision is not None:
            c.decisions += 1
            d = upd.new_decision
            out.decision = d
            self.last_decision = d
            out.decision_stamp_us = out.stamp_us - int(round((t - d.t) * 1e6))
        if self.runner.phase == IDLE and self._pending is not None:
            self._apply_pending()

    def _idle_output(self, out: FrameOutput) -> FrameOutput:
        out.phase = self.runner.phase
        return out

    # ------------------------------------------------------------------ visualisation helpers
    def simulated_paths(self, lookahead: float) -> tuple[list, np.ndarray] | None:
        """Simulated positions of every hypothesis from onset to ``elapsed + lookahead`` (s).

        Returns ``(labels, positions (S, H, 3) in metres)``, or None when no episode state exists or the
        mode's rollout policy keeps no trajectories.
        """
        with self._lock:
            st = self._episode_state
            pol = getattr(self.runner.recognizer, "rollout_policy", None)
            traj = getattr(pol, "trajectories", None) if pol is not None else None
            dt = getattr(pol, "dt", None)
            if st is None or traj is None or not dt:
                return None
            n = min(traj.shape[0], int(math.ceil((st.elapsed + lookahead) / dt)) + 1)
            if traj.shape[1] != len(st.labels):
                return None
            return list(st.labels), np.array(traj[: max(n, 2)])

    def observed(self) -> list:
        """Copy of the observed wrist positions of the current / last episode (metres), safe from any thread."""
        with self._lock:
            return list(self.observed_path)

    def snapshot(self) -> dict:
        """Consistent copy of the counters and status for the diagnostics."""
        with self._lock:
            d = self.last_decision
            return {
                "counters": self.counters.copy(),
                "phase": self.runner.phase,
                "episode": self.runner.episode,
                "threshold": self.threshold,
                "mode": self.params.mode,
                "model_path": self.model_path,
                "behaviours": list(self.library.behaviours_),
                "pending_change": self._pending is not None,
                "unknown_markers": list(self.unknown_markers),
                "last_error": self.last_error,
                "held_objects": sorted(self._held),
                "last_decision": None
                if d is None
                else f"{d.behaviour} {d.object} (ratio {d.ratio:.3g}, {d.elapsed * 1e3:.0f} ms after onset)",
            }
