"""The online recognizer (paper section 3.4): equations (6) and (7) and the Upsilon rule, frame by frame.

Streaming use at the mocap rate::

    rec = OnlineRecognizer(library, threshold=1.9)
    state = rec.start(t0, hand_position, {"LO": p_lo, "RO": p_ro}, hand_velocity)
    for t, x in frames:
        state = rec.update(t, x)          # state.signals, state.decision (None until the rule fires)

Batch use over a recorded trial: :func:`recognize_trial`.

Hypothesis k = i * n + j is behaviour i on object j (behaviour-major); ``state.labels[k]`` names it.
Missing / NaN hand frames are skipped (nothing accumulated); a frame older than the previous one raises
:class:`FrameOrderError`; a repeated frame (same time) is ignored.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.error_models import ErrorModel, EuclideanError
from dmp_recognition.recognition.rollout_policies import OpenLoopFromOnset, RolloutPolicy
from dmp_recognition.recognition.signals import recognition_signals, top_two


class RecognizerInputError(ValueError):
    """Input to the recognizer has the wrong shape, NaN objects, or an unknown object/behaviour."""


class FrameOrderError(RecognizerInputError):
    """A frame is older than the previous frame of the episode."""


@dataclass
class Decision:
    """The recognizer's decision (the Upsilon rule fired).

    Attributes
    ----------
    behaviour, object : str
        Decided behaviour and object names.
    hypothesis : int
        Index k of the winning hypothesis.
    t : float
        Time of the deciding frame, s.
    elapsed : float
        Seconds since the episode start (motion onset).
    frame : int
        Index of the deciding frame in the episode (0 = onset frame).
    ratio : float
        rs_1 / rs_2 at the decision (may be inf for very large error gaps).
    threshold : float
        The Upsilon in force.
    object_position : array, shape (D,)
        Centre of the decided object at the episode start, metres.
    """

    behaviour: str
    object: str
    hypothesis: int
    t: float
    elapsed: float
    frame: int
    ratio: float
    threshold: float
    object_position: np.ndarray


@dataclass
class RecognitionState:
    """Snapshot after a frame. Arrays are copies the caller may keep."""

    t: float
    elapsed: float
    frames: int
    labels: list
    errors: np.ndarray
    signals: np.ndarray
    best: int
    ratio: float
    decision: Decision | None
    skipped: int = 0
    rejected: bool = False  # reject option (modes "reject"): no known action explains the motion
    fit: float = float("nan")  # goodness of fit of the best hypothesis (chi^2 per dof; NaN when not computed)
    reject_reason: str = ""  # why ``rejected``: "fit" (during the motion) or "rest" (rest check at its end)
    rest_misfit: float = float("nan")  # smallest rest misfit at the episode end, m (NaN before / without a check)

    @property
    def decided(self) -> bool:
        """True once the Upsilon rule has fired in this episode."""
        return self.decision is not None

    @property
    def best_label(self) -> tuple[str, str]:
        """(behaviour, object) of the highest signal now."""
        return self.labels[self.best]


class OnlineRecognizer:
    """Simulate-observe-compare loop over m behaviours x n objects.

    Parameters
    ----------
    library : BehaviourLibrary
        Learned behaviours.
    threshold : float, optional (default: 1.9)
        Upsilon; the paper's operating point is 1.9. ``math.inf`` never decides (signals only).
    rollout_policy : RolloutPolicy, optional
        Default :class:`OpenLoopFromOnset` at ``1 / rate_hz`` (paper mode).
    error_model : ErrorModel, optional
        Default :class:`EuclideanError` (paper equation 6).
    rate_hz : float, optional (default: 30)
        Mocap rate the default rollout samples at, Hz.
    score_scale : float, optional (default: 1)
        Factor on every frame's cost: the factory sets it so that scores are sums per frame of the model's own
        rate (thresholds do not depend on the stream's rate; :mod:`~dmp_recognition.recognition.factory`).
    velocity_window : int, optional (default: 5)
        Frames of the causal velocity fit (5 frames = 0.17 s at 30 Hz; the factory keeps that duration).
    """

    def __init__(
        self,
        library,
        threshold: float = 1.9,
        rollout_policy: RolloutPolicy | None = None,
        error_model: ErrorModel | None = None,
        rate_hz: float = 30.0,
        score_scale: float = 1.0,
        velocity_window: int = pp.VELOCITY_WINDOW_FRAMES,
    ) -> None:
        if threshold is None or not threshold >= 1.0:
            raise RecognizerInputError(f"threshold (Upsilon) must be >= 1, got {threshold}")
        library._check_fitted()
        self.library = library
        self.threshold = float(threshold)
        self.rate_hz = float(rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise RecognizerInputError(f"rate_hz must be a positive frame rate, got {rate_hz!r}")
        self.score_scale = float(score_scale)
        if not (math.isfinite(self.score_scale) and self.score_scale > 0):
            raise RecognizerInputError(f"score_scale must be a positive number, got {score_scale!r}")
        if int(velocity_window) < 2:
            raise RecognizerInputError(f"velocity_window must be >= 2 frames, got {velocity_window!r}")
        self.velocity_window = int(velocity_window)
        self.speed_threshold = model_speed_threshold(library)
        self.rollout_policy = rollout_policy or OpenLoopFromOnset(dt=1.0 / self.rate_hz)
        self.error_model = error_model or EuclideanError()
        self._log_threshold = math.log(self.threshold) if math.isfinite(self.threshold) else math.inf
        self._active = False

    # ------------------------------------------------------------------ episode
    def _objects(self, objects) -> tuple[list, np.ndarray]:
        dim = self.library.dim_
        if isinstance(objects, Mapping):
            names = [str(k) for k in objects]
            pos = [np.asarray(v, dtype=float) for v in objects.values()]
        else:
            arr = np.asarray(objects, dtype=float)
            if arr.ndim != 2:
                raise RecognizerInputError(f"objects must be a mapping name -> ({dim},) or an (n, {dim}) array")
            names, pos = [f"object{j}" for j in range(arr.shape[0])], list(arr)
        if not names:
            raise RecognizerInputError("at least one object is needed")
        for name, p in zip(names, pos):
            if p.shape != (dim,):
                raise RecognizerInputError(f"object {name!r} must have shape ({dim},), got {p.shape}")
        arr = np.array(pos)
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if bad.size:
            raise RecognizerInputError(f"object {names[bad[0]]!r} position is NaN/inf: {arr[bad[0]]}")
        return names, arr

    def _vector(self, x, what: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.library.dim_,):
            raise RecognizerInputError(f"{what} must have shape ({self.library.dim_},), got {a.shape}")
        return a

    def reject_option(self) -> tuple[float, float]:
        """(reject threshold, hold threshold) on the fit statistic ``state.fit``, as offline evaluation applies
        them (:class:`~dmp_recognition.evaluation.comparison.ModeRecord`); (inf, inf): no reject option."""
        return math.inf, math.inf

    def start(self, t0: float, hand_position: np.ndarray, objects, hand_velocity: np.ndarray) -> RecognitionState:
        """Begin an episode at motion onset.

        Parameters
        ----------
        t0 : float
            Onset time, s.
        hand_position : array, shape (D,)
            Observed hand position at onset, metres (world frame); must be finite.
        objects : mapping str -> array (D,), or array (n, D)
            Object centres, metres.
        hand_velocity : array, shape (D,)
            Observed hand velocity at onset, m/s (e.g. from
            :class:`~dmp_recognition.preprocessing.CausalVelocityEstimator`).
        """
        x0 = self._vector(hand_position, "hand_position")
        v0 = self._vector(hand_velocity, "hand_velocity")
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(v0))):
            raise RecognizerInputError("the onset hand position and velocity must be finite (observed)")
        if not math.isfinite(t0):
            raise RecognizerInputError("t0 must be finite")
        self.object_names, self.goals = self._objects(objects)
        self.labels = [(b, o) for b in self.library.behaviours_ for o in self.object_names]
        H = len(self.labels)
        self.rollout_policy.start(self.library, t0, x0, v0, self.goals)
        self.error_model.bind(self.labels)
        self.t0 = float(t0)
        self._t_last = float(t0)
        self._errors = np.zeros(H)
        self._frames = 1
        self._skipped = 0
        self._decision: Decision | None = None
        self._velocity = pp.CausalVelocityEstimator(window=self.velocity_window)
        self._velocity.push(t0, x0)
        self._active = True
        return self._state(t0)

    def _state(self, t: float, top: tuple | None = None) -> RecognitionState:
        best, e1, e2 = top if top is not None else top_two(self._errors)
        ratio = signal_ratio(e2 - e1)
        return RecognitionState(
            t=t,
            elapsed=t - self.t0,
            frames=self._frames,
            labels=self.labels,
            errors=self._errors.copy(),
            signals=recognition_signals(self._errors),
            best=best,
            ratio=ratio,
            decision=self._decision,
            skipped=self._skipped,
        )

    def _accept_frame(self, t: float, hand_position) -> tuple[float, np.ndarray] | None:
        """Check a frame (time s, position m): raises on bad input, returns None for a frame to skip (same time
        as the previous one, or occluded / NaN; counted in ``skipped``), else ``(t, x)`` (and records ``t``)."""
        if not self._active:
            raise RuntimeError("call start() before update()")
        t = float(t)
        if not math.isfinite(t):
            raise FrameOrderError(f"frame time must be finite, got {t}")
        if t < self._t_last:
            raise FrameOrderError(f"frame at t={t:.6f} s is older than the previous frame (t={self._t_last:.6f} s)")
        x = np.asarray(hand_position, dtype=float)
        if x.shape != (self.library.dim_,):
            raise RecognizerInputError(f"hand_position must have shape ({self.library.dim_},), got {x.shape}")
        if t == self._t_last or not np.all(np.isfinite(x)):
            self._skipped += 1
            return None
        self._t_last = t
        return t, x

    def update(self, t: float, hand_position: np.ndarray) -> RecognitionState:
        """Add one observed frame (time s, hand position m; NaN = occluded) and return the new state."""
        frame = self._accept_frame(t, hand_position)
        if frame is None:
            return self._state(self._t_last)
        t, x = frame
        if self.rollout_policy.uses_velocity:
            self._velocity.push(t, x)
            velocity = self._velocity.velocity()
        else:
            velocity = None
        out = self.rollout_policy.predict(t, x, velocity)
        if out is not None:
            predicted, lead = out
            self._errors += self.score_scale * self.error_model.cost(predicted, x, lead)
        self._frames += 1
        top = top_two(self._errors)
        if self._decision is None and math.isfinite(self._log_threshold):
            best, e1, e2 = top
            if e2 - e1 > self._log_threshold:
                self._decision = self._make_decision(best, e2 - e1, t)
        return self._state(t, top)

    def _make_decision(self, best: int, gap: float, t: float) -> Decision:
        """The decision for hypothesis ``best`` with score gap ``gap`` at frame time ``t`` (the current frame)."""
        b, o = self.labels[best]
        return Decision(
            behaviour=b,
            object=o,
            hypothesis=best,
            t=t,
            elapsed=t - self.t0,
            frame=self._frames - 1,
            ratio=signal_ratio(gap),
            threshold=self.threshold,
            object_position=self.goals[self.object_names.index(o)].copy(),
        )

    def finish(self, t: float, hand_position=None) -> RecognitionState:
        """End-of-motion checks at time ``t`` (s) with the hand's rest position (m; None or NaN: the last observed
        one), before :meth:`stop`. Paper mode has none and returns the current state; the extended modes run their
        rest check here (:mod:`~dmp_recognition.recognition.rest_check`)."""
        if not self._active:
            raise RuntimeError("call start() before finish()")
        return self._state(self._t_last)

    @property
    def active(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._active

    def stop(self) -> None:
        """End the episode (further updates raise until the next start)."""
        self._active = False


@dataclass
class RecognitionResult:
    """Recognition of one trial (batch API).

    Attributes
    ----------
    labels : list of (str, str)
        Hypothesis labels.
    t : array, shape (F,)
        Times of the episode's frames (onset first), s.
    errors, signals : arrays, shape (F, H)
        Cumulative errors and signals after each frame (held over skipped frames).
    observed : array of bool, shape (F,)
        False for occluded frames.
    decision : Decision or None
    onset, stop : int
        Trimmed motion as frame indices of the trial: the episode covers ``trial.t[onset:stop]``.
    true_label : tuple or None
    """

    labels: list
    t: np.ndarray
    errors: np.ndarray
    signals: np.ndarray
    observed: np.ndarray
    decision: Decision | None
    onset: int
    stop: int
    true_label: tuple | None = None
    meta: dict = field(default_factory=dict)
    rejected: bool = False  # the episode ended rejected ("no known action": reject option or rest check)
    rest_misfit: float = float("nan")  # smallest rest misfit at the end, m (NaN without a rest check)

    @property
    def motion_frames(self) -> int:
        """Length of the trimmed motion, frames."""
        return self.stop - self.onset

    def fraction_at(self, frame: int) -> float:
        """Share of the motion completed at episode frame index ``frame`` (the paper's % completed / 100)."""
        return (frame + 1) / self.motion_frames

    @property
    def decision_fraction(self) -> float | None:
        """Share of the motion completed when deciding, or None without a decision."""
        return None if self.decision is None else self.fraction_at(self.decision.frame)

    @property
    def correct(self) -> bool:
        """True when a decision was taken and equals the true label."""
        return self.decision is not None and (self.decision.behaviour, self.decision.object) == self.true_label


def model_speed_threshold(library) -> float:
    """The speed threshold (m/s) a library was trained with (its trimming threshold; the default 0.05 m/s when
    it was trained untrimmed): episodes are trimmed with it wherever the library is applied."""
    value = getattr(library, "speed_threshold", None)
    return pp.DEFAULT_SPEED_THRESHOLD if value is None else float(value)


def signal_ratio(gap: float) -> float:
    """rs_1 / rs_2 of two hypotheses whose scores differ by ``gap`` (eq. 7: exp(gap); inf beyond float range)."""
    return math.exp(gap) if gap < 700 else math.inf


def episode_bounds(trial, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD, onset_delay: int = 0) -> tuple[int, int]:
    """(onset, stop) frame indices of a trial's episode as :func:`recognize_trial` runs it: the speed-trimmed
    motion, started ``onset_delay`` frames late and at its first observed frame."""
    x = trial.hand
    onset, stop = pp.trim_by_speed(trial.t, x, threshold=speed_threshold)
    onset = min(onset + int(onset_delay), stop - 1)
    while onset < stop - 1 and not np.all(np.isfinite(x[onset])):
        onset += 1
    return int(onset), int(stop)


def onset_state(t: np.ndarray, x: np.ndarray, onset: int, window: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Observed position and causal velocity estimate at frame ``onset`` (past frames only)."""
    est = pp.CausalVelocityEstimator(window=window)
    for k in range(max(0, onset - window + 1), onset + 1):
        est.push(t[k], x[k])
    v = est.velocity()
    return np.asarray(x[onset], dtype=float), (np.zeros(x.shape[1]) if v is None else v)


def recognize_trial(
    recognizer: OnlineRecognizer, trial, speed_threshold: float | None = None, onset_delay: int = 0
) -> RecognitionResult:
    """Run the streaming recognizer over one trial's trimmed motion (batch API).

    The motion is trimmed with ``speed_threshold`` (m/s; default: the recognizer's, i.e. the one its library
    was trained with) as in the paper; the episode starts at the first
    trimmed frame that is observed (plus ``onset_delay`` frames, a stress test of late onset detection),
    with the velocity estimated from past frames only, and ends at the trimmed end, where
    :meth:`OnlineRecognizer.finish` gets the last observed frame as the rest position.
    """
    t, x = trial.t, trial.hand
    if speed_threshold is None:
        speed_threshold = getattr(recognizer, "speed_threshold", pp.DEFAULT_SPEED_THRESHOLD)
    onset, stop = episode_bounds(trial, speed_threshold, onset_delay)
    x0, v0 = onset_state(t, x, onset, window=getattr(recognizer, "velocity_window", pp.VELOCITY_WINDOW_FRAMES))
    objects = {name: trial.object_position(name, onset) for name in trial.objects}
    state = recognizer.start(t[onset], x0, objects, v0)
    F = stop - onset
    errors = np.zeros((F, len(state.labels)))
    signals = np.zeros_like(errors)
    observed = np.zeros(F, dtype=bool)
    errors[0], signals[0], observed[0] = state.errors, state.signals, True
    for k in range(1, F):
        state = recognizer.update(t[onset + k], x[onset + k])
        errors[k], signals[k] = state.errors, state.signals
        observed[k] = bool(np.all(np.isfinite(x[onset + k])))
    seen = np.flatnonzero(observed)
    state = recognizer.finish(t[onset + int(seen[-1])], x[onset + int(seen[-1])])
    decision = state.decision
    if decision is not None:
        # the recognizer counts observed frames; report the decision frame as an index into the motion
        decision.frame = int(np.searchsorted(t[onset:stop], decision.t))
    recognizer.stop()
    return RecognitionResult(
        labels=list(state.labels),
        t=t[onset:stop].copy(),
        errors=errors,
        signals=signals,
        observed=observed,
        decision=decision,
        onset=onset,
        stop=stop,
        true_label=trial.label if trial.behaviour is not None else None,
        rejected=bool(state.rejected),
        rest_misfit=float(state.rest_misfit),
    )
