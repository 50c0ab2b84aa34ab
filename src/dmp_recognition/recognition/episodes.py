"""Online episode logic: motion onset and rest detection on a live stream, driving the recognizer.

The offline evaluation trims recorded trials with a zero-phase filter (:func:`preprocessing.trim_by_speed`);
a live stream has only past frames. :class:`MotionSegmenter` detects onset when the causal speed estimate
exceeds ``speed_threshold`` for ``confirm_frames`` consecutive frames (the episode then starts at the first of
them) and the end when the speed stays below the threshold for ``rest_duration`` seconds.
:class:`EpisodeRunner` couples it with an :class:`~dmp_recognition.recognition.recognizer.OnlineRecognizer`:
it is what the ROS recognizer node runs, and what tests run offline on the same frames to predict the node's
decisions exactly.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.recognizer import Decision, FrameOrderError, OnlineRecognizer, RecognitionState

# segmentation defaults, defined once (the node's ~segmentation/*, the console, the log tools use these)
CONFIRM_FRAMES = 3  # frames above / below the speed threshold that confirm an onset / a rest
REST_DURATION_S = 0.3  # s of rest that end an episode
MAX_EPISODE_DURATION_S = 5.0  # s: a longer episode is ended undecided

IDLE, OBSERVING, DECIDED = "idle", "observing", "decided"


@dataclass
class SegmentEvent:
    """An event of :class:`MotionSegmenter`.

    ``kind`` is ``"onset"`` (``t``, ``position``, ``velocity`` of the first moving frame, ``replay`` the frames
    after it already received) or ``"end"`` (``t`` of the frame that completed the rest, ``reason``, ``position``
    the mean hand position over the rest, metres: where the hand came to rest, for the rest check).
    """

    kind: str
    t: float
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    replay: list = field(default_factory=list)
    reason: str = ""


class MotionSegmenter:
    """Causal onset / rest detection on a stream of hand positions.

    The speed compared with the threshold comes from a straight-line fit over the last ``velocity_window``
    frames (robust to marker noise and tremor at rest); the onset velocity handed to the recognizer comes from
    a quadratic fit over the same frames (no lag while the hand accelerates).

    Parameters
    ----------
    speed_threshold : float, optional (default: 0.05)
        m/s, the paper's threshold.
    confirm_frames : int, optional (default: 3)
        Consecutive frames above the threshold needed to accept an onset (rejects single tremor spikes).
    rest_duration : float, optional (default: 0.3)
        Seconds below the threshold that end a motion.
    velocity_window : int, optional (default: 5)
        Frames of the causal velocity fit.
    """

    def __init__(
        self,
        speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD,
        confirm_frames: int = CONFIRM_FRAMES,
        rest_duration: float = REST_DURATION_S,
        velocity_window: int = pp.VELOCITY_WINDOW_FRAMES,
    ) -> None:
        if speed_threshold <= 0 or confirm_frames < 1 or rest_duration < 0 or velocity_window < 2:
            raise ValueError("need speed_threshold > 0, confirm_frames >= 1, rest_duration >= 0, velocity_window >= 2")
        self.speed_threshold = float(speed_threshold)
        self.confirm_frames = int(confirm_frames)
        self.rest_duration = float(rest_duration)
        self.velocity_window = int(velocity_window)
        self.reset()

    def reset(self) -> None:
        """Forget the history and return to rest."""
        self._vel = pp.CausalVelocityEstimator(self.velocity_window, degree=2)
        self._detect = pp.CausalVelocityEstimator(self.velocity_window, degree=1)
        self._pending: deque = deque(maxlen=self.confirm_frames)
        self.moving = False
        self._rest_since: float | None = None
        self._rest_positions: list = []
        self._t_last = -math.inf
        self.speed = 0.0

    def push(self, t: float, x: np.ndarray) -> list[SegmentEvent]:
        """Add a frame (time s, position m; NaN = not visible) and return the events it causes."""
        if t < self._t_last:
            raise FrameOrderError(f"frame at t={t:.6f} s is older than the previous one (t={self._t_last:.6f} s)")
        x = np.asarray(x, dtype=float)
        if t == self._t_last or not np.all(np.isfinite(x)):
            return []
        self._t_last = t
        self._vel.push(t, x)
        self._detect.push(t, x)
        v = self._vel.velocity()
        v_detect = self._detect.velocity()
        self.speed = 0.0 if v_detect is None else float(np.linalg.norm(v_detect))
        events: list[SegmentEvent] = []
        if not self.moving:
            if v is not None and self.speed > self.speed_threshold:
                self._pending.append((t, x.copy(), v.copy()))
                if len(self._pending) == self.confirm_frames:
                    t0, x0, v0 = self._pending[0]
                    replay = [(tt, xx) for tt, xx, _ in list(self._pending)[1:]]
                    events.append(SegmentEvent("onset", t0, x0, v0, replay))
                    self._pending.clear()
                    self.moving, self._rest_since = True, None
            else:
                self._pending.clear()
        else:
            if self.speed <= self.speed_threshold:
                if self._rest_since is None:
                    self._rest_since, self._rest_positions = t, []
                self._rest_positions.append(x.copy())
                if t - self._rest_since >= self.rest_duration:
                    events.append(SegmentEvent("end", t, position=np.mean(self._rest_positions, axis=0), reason="rest"))
                    self.moving, self._rest_since = False, None
            else:
                self._rest_since = None
        return events


@dataclass
class EpisodeUpdate:
    """What one frame did: the recognizer state (None when idle), events, a new decision if any, and the final
    state of an episode that ended on this frame."""

    state: RecognitionState | None
    phase: str
    events: list
    new_decision: Decision | None = None
    episode: int = 0
    final_state: RecognitionState | None = None  # set on the frame that ended an episode (after its end checks)

    @property
    def ended_rejected(self) -> bool:
        """True on the frame that ended an episode the recognizer rejected (e.g. by its rest check)."""
        return self.final_state is not None and self.final_state.rejected


class EpisodeRunner:
    """Segmenter + recognizer: one recognition episode per detected motion, one decision per episode.

    Parameters
    ----------
    recognizer : OnlineRecognizer
    segmenter : MotionSegmenter, optional
    max_episode_duration : float, optional (default: 5.0)
        Seconds after which an episode is ended even without a rest: the first frame later than that after
        onset ends it (reason ``max_duration``) and is not given to the recognizer, so a frame far in the future
        never extends a rollout.
    """

    def __init__(
        self,
        recognizer: OnlineRecognizer,
        segmenter: MotionSegmenter | None = None,
        max_episode_duration: float = MAX_EPISODE_DURATION_S,
    ) -> None:
        self.recognizer = recognizer
        self.segmenter = segmenter or MotionSegmenter()
        self.max_episode_duration = float(max_episode_duration)
        self.episode = 0
        self.phase = IDLE
        self._t0 = math.nan
        self._state: RecognitionState | None = None
        self._final: RecognitionState | None = None

    def reset(self) -> None:
        """End any episode and forget the motion history (e.g. on a reset service call)."""
        self.recognizer.stop()
        self.segmenter.reset()
        self.phase = IDLE
        self._state = None

    def push(self, t: float, hand: np.ndarray, objects) -> EpisodeUpdate:
        """Add a frame: time (s), hand position (m, NaN if occluded), object centres (mapping name -> (D,))."""
        events = self.segmenter.push(t, hand)
        new_decision = None
        for ev in events:
            if ev.kind == "onset":
                assert ev.position is not None and ev.velocity is not None  # an onset event carries both
                self.episode += 1
                self._state = self.recognizer.start(ev.t, ev.position, objects, ev.velocity)
                self._t0 = float(ev.t)
                self.phase = OBSERVING
                for tt, xx in ev.replay:
                    self._state = self.recognizer.update(tt, xx)
            elif ev.kind == "end" and self.phase != IDLE:
                self._finish(t, ev.position if ev.position is not None else hand)
                self.phase = IDLE
        if self.phase != IDLE and not any(ev.kind == "onset" for ev in events):
            if t - self._t0 > self.max_episode_duration:
                # beyond the episode limit (a long motion, or a jump forward in time): the episode ends without
                # this frame, so no rollout is ever extended past the limit
                events.append(SegmentEvent("end", t, reason="max_duration"))
                self._finish(t, hand)
                self.segmenter.reset()
                self.phase = IDLE
            else:
                self._state = self.recognizer.update(t, hand)
        if self._state is not None and self._state.decision is not None and self.phase == OBSERVING:
            self.phase = DECIDED
            new_decision = self._state.decision
        final = self._final
        self._final = None
        return EpisodeUpdate(
            state=self._state if self.phase != IDLE else None,
            phase=self.phase,
            events=events,
            new_decision=new_decision,
            episode=self.episode,
            final_state=final,
        )

    def _finish(self, t: float, hand) -> None:
        """End the episode: the recognizer's end-of-motion checks (rest check) on the current position, then stop;
        the final state goes out with this frame's update."""
        self._final = self.recognizer.finish(t, hand)
        self.recognizer.stop()
