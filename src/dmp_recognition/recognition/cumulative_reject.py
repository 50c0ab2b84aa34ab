"""Reject during the motion from the calibrated residuals: mode ``fused_reject``.

The fused mode (:mod:`~dmp_recognition.recognition.fusion`) at its likelihood weight scores every hypothesis on
one log-likelihood scale: ``score / b`` is the negative log-likelihood (nats) of the motion so far under that
hypothesis, with ``b`` the mean generative residual on validation (m). Its per-frame mean for the best
hypothesis::

    m(t) = min_h score_h(t) / (b * (1 + (t - t0) * model rate))                   (nats per model frame)

stays near its known level (about ``leads + dim / 2``) while a known behaviour is under way and grows when the
motion is none of them (no behaviour's predictions nor demonstrations follow it). The statistic is calibrated as a
curve over time since onset: ``c(k)`` is the median of ``m`` over known validation trials after ``k`` model frames
(a trial that has ended holds its last value; between frames, as at other stream rates, linear). Online the ratio
``m(t) / c(k)`` is the fit statistic (``state.fit``); once ``k >= reject_min_frames`` and before a decision, a ratio
above ``reject_threshold`` rejects the episode ("no known action": ``state.rejected``, ``reject_reason`` "fit") and
no decision follows; until the ratio is known no decision is taken (as with the reject option of the calibrated
modes). The threshold comes from known validation trials
(:func:`~dmp_recognition.evaluation.comparison.reject_threshold_from`: 1.25 x the 95 % quantile of their largest
ratio), never from unknown ones.

Optionally the decision is *held*: with ``hold_threshold`` set (below the reject threshold), no decision is taken
while the ratio is above it, so a motion whose fit is doubtful but not yet bad enough to reject is given more
frames before the robot reacts; the ratio may then cross the reject threshold. The deployed folder's
configuration of this mode (:mod:`~dmp_recognition.recognition.deployment`) sets it to the 95 % quantile of the
known validation trials' largest ratio (the reject threshold without its margin).

The curve is stored as JSON (:class:`RejectCurve`), checked on load.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmp_recognition.recognition import fusion as fu
from dmp_recognition.recognition.fusion import FusedRecognizer
from dmp_recognition.recognition.model_files import read_json, write_json
from dmp_recognition.recognition.recognizer import RecognizerInputError

CURVE_FORMAT = "dmp_recognition.reject_curve"
CURVE_VERSION = 1
DEFAULT_MIN_FRAMES = 5  # model frames before the statistic is judged


class RejectCurveError(ValueError):
    """A reject curve is missing, malformed, or unusable."""


@dataclass
class RejectCurve:
    """Median per-frame NLL of the best hypothesis on known validation trials, per model frame since onset.

    Attributes
    ----------
    values : array (K,)
        c(k), nats per model frame (held at the last value beyond K).
    rate_hz : float
        The model's frame rate (k counts its frames), Hz.
    residual_mean_m : float
        ``b``: mean generative residual on validation, m (the NLL unit of the fused score).
    reject_threshold : float or None
        Largest acceptable ratio m / c (None until calibrated).
    """

    values: np.ndarray
    rate_hz: float
    residual_mean_m: float
    reject_threshold: float | None = None
    report: dict = field(default_factory=dict)

    def at(self, k) -> np.ndarray:
        """c(k) for model frames ``k`` since onset (fractional between frames, as a stream at another rate gives:
        linear between the curve's frames; held at both ends)."""
        return np.interp(np.asarray(k, dtype=float), np.arange(len(self.values)), self.values)

    def to_dict(self) -> dict:
        """JSON-serialisable form."""
        return {
            "format": CURVE_FORMAT,
            "version": CURVE_VERSION,
            "values_nats": self.values.tolist(),
            "rate_hz": self.rate_hz,
            "residual_mean_m": self.residual_mean_m,
            "reject_threshold": self.reject_threshold,
            "report": self.report,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the curve as JSON to ``path``; returns the path."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> RejectCurve:
        """Read a curve written by :meth:`save`; raises :class:`RejectCurveError` naming the problem."""
        d = read_json(path, CURVE_FORMAT, CURVE_VERSION, RejectCurveError, "reject curve")
        try:
            values = np.asarray(d["values_nats"], dtype=float)
            rate, b = float(d["rate_hz"]), float(d["residual_mean_m"])
            th = d.get("reject_threshold")
            th = None if th is None else float(th)
        except (KeyError, TypeError, ValueError) as exc:
            raise RejectCurveError(f"{path}: missing or invalid field ({exc})") from None
        curve = cls(
            values=values, rate_hz=rate, residual_mean_m=b, reject_threshold=th, report=dict(d.get("report", {}))
        )
        try:
            curve.check()
        except RejectCurveError as exc:
            raise RejectCurveError(f"{path}: {exc}") from None
        return curve

    def check(self) -> None:
        """Raise :class:`RejectCurveError` unless every field is usable."""
        v = self.values
        if v.ndim != 1 or not v.size or not np.all(np.isfinite(v) & (v > 0)):
            raise RejectCurveError("values_nats must be positive finite numbers")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise RejectCurveError("rate_hz must be a positive number of Hz")
        if not (math.isfinite(self.residual_mean_m) and self.residual_mean_m > 0):
            raise RejectCurveError("residual_mean_m must be a positive distance in metres")
        if self.reject_threshold is not None and not self.reject_threshold > 0:
            raise RejectCurveError("reject_threshold must be > 0")


def as_curve(value) -> RejectCurve:
    """:class:`RejectCurve` from an instance or the path of its JSON file."""
    if isinstance(value, RejectCurve):
        value.check()
        return value
    if isinstance(value, (str, os.PathLike)):
        return RejectCurve.load(value)
    raise RejectCurveError(
        "mode 'fused_reject' needs `reject_curve`: a RejectCurve or the path of its JSON file, "
        f"got {type(value).__name__}"
    )


def per_frame_nll(errors: np.ndarray, t: np.ndarray, residual_mean_m: float, rate_hz: float) -> np.ndarray:
    """m(t) of a record: best score / (b * (1 + t * model rate)); ``errors`` (F, H) fused scores (m), ``t`` (F,)
    seconds since onset."""
    return errors.min(axis=1) / (float(residual_mean_m) * (1.0 + np.asarray(t) * float(rate_hz)))


def fit_curve(records: Sequence, residual_mean_m: float, rate_hz: float) -> RejectCurve:
    """The median curve c(k) from known validation records of the fused mode (``errors``, ``t``)."""
    if not records:
        raise RejectCurveError("fit_curve needs known validation records")
    series = []
    for r in records:
        m = per_frame_nll(r.errors, r.t, residual_mean_m, rate_hz)
        k = np.rint(np.asarray(r.t) * rate_hz).astype(int)
        full = np.empty(k.max() + 1)
        full[:] = np.nan
        full[k] = m
        for i in range(1, len(full)):  # frames without a record (occluded) hold the previous value
            if not np.isfinite(full[i]):
                full[i] = full[i - 1]
        series.append(full)
    K = max(len(s) for s in series)
    grid = np.array([np.concatenate([s, np.full(K - len(s), s[-1])]) for s in series])
    values = np.maximum(np.median(grid, axis=0), 1e-9)
    return RejectCurve(
        values=values,
        rate_hz=float(rate_hz),
        residual_mean_m=float(residual_mean_m),
        report={"fitted_on": f"{len(records)} known validation trials", "statistic": "median"},
    )


def model_frames(elapsed, rate_hz: float):
    """Model frames since onset for ``elapsed`` seconds (float or array) at the curve's ``rate_hz``: fractional for a
    stream at another rate; within 1e-6 of a whole frame it is that frame, so timestamps that differ in their last
    digits give the same frame."""
    return fu.snap_frames(np.asarray(elapsed, dtype=float) * float(rate_hz))


def fit_ratio(records: Sequence, curve: RejectCurve, min_frames: int = DEFAULT_MIN_FRAMES) -> list:
    """Per-record ratio m / c(k) (NaN before ``min_frames`` model frames): exactly ``state.fit`` of the mode."""
    out = []
    for r in records:
        k = model_frames(r.t, curve.rate_hz)
        ratio = per_frame_nll(r.errors, r.t, curve.residual_mean_m, curve.rate_hz) / curve.at(k)
        out.append(np.where(k >= int(min_frames), ratio, np.nan))
    return out


def with_ratio(
    records: Sequence,
    curve: RejectCurve,
    min_frames: int = DEFAULT_MIN_FRAMES,
    reject_threshold: float = math.inf,
    hold_threshold: float = math.inf,
) -> list:
    """Copies of :class:`~dmp_recognition.evaluation.comparison.ModeRecord` s of the fused mode with the ratio as
    their fit statistic, the reject option at ``reject_threshold`` and the decision held while the ratio is above
    ``hold_threshold`` (what mode ``fused_reject`` does online)."""
    import copy

    out = []
    for r, f in zip(records, fit_ratio(records, curve, min_frames)):
        c = copy.copy(r)
        c.fit, c.reject_threshold, c.hold_threshold = f, float(reject_threshold), float(hold_threshold)
        out.append(c)
    return out


class FusedRejectRecognizer(FusedRecognizer):
    """:class:`FusedRecognizer` with the reject statistic of the module docstring.

    Parameters
    ----------
    reject_curve : RejectCurve or path
    reject_threshold : float, optional (default: the curve's)
        Largest acceptable ratio m / c.
    reject_min_frames : int, optional (default: 5)
        Model frames since onset before the ratio is judged (and a decision may be taken).
    hold_threshold : float or None, optional (default: None = no hold)
        No decision while the ratio is above this (see the module docstring); at most ``reject_threshold``.
    **kwargs
        Those of :class:`FusedRecognizer`.
    """

    def __init__(
        self,
        library,
        reject_curve,
        reject_threshold: float | None = None,
        reject_min_frames: int = DEFAULT_MIN_FRAMES,
        hold_threshold: float | None = None,
        **kwargs,
    ) -> None:
        super().__init__(library, **kwargs)
        self.curve = as_curve(reject_curve)
        th = self.curve.reject_threshold if reject_threshold is None else reject_threshold
        if th is None:
            raise RecognizerInputError("mode 'fused_reject' needs `reject_threshold` or a calibrated reject curve")
        th = float(th)
        if not th > 0:
            raise RecognizerInputError(f"reject_threshold must be > 0, got {reject_threshold!r}")
        if int(reject_min_frames) != reject_min_frames or reject_min_frames < 0:
            raise RecognizerInputError(f"reject_min_frames must be a whole number >= 0, got {reject_min_frames!r}")
        self.cum_reject_threshold, self.reject_min_frames = th, int(reject_min_frames)
        hold = math.inf if hold_threshold is None else float(hold_threshold)
        if not hold > 0:  # NaN fails too
            raise RecognizerInputError(f"hold_threshold must be > 0 (or none), got {hold_threshold!r}")
        if math.isfinite(hold) and hold > th:
            raise RecognizerInputError(
                f"hold_threshold {hold:g} is above the reject threshold {th:g}: a held decision could never be taken "
                "before the reject"
            )
        self.hold_threshold = hold

    def reject_option(self) -> tuple[float, float]:
        """(reject threshold, hold threshold) on the ratio m / c."""
        return self.cum_reject_threshold, self.hold_threshold

    def _ratio(self, t: float) -> float:
        k = float(model_frames(t - self.t0, self.curve.rate_hz))
        if k < self.reject_min_frames:
            return math.nan
        m = float(self._errors.min()) / (self.curve.residual_mean_m * (1.0 + (t - self.t0) * self.curve.rate_hz))
        return m / float(self.curve.at(k))  # k >= 0 here: c(k) held at the end

    def start(self, t0, hand_position, objects, hand_velocity):
        super().start(t0, hand_position, objects, hand_velocity)
        self._fit = self._ratio(float(t0))
        return self._state(float(t0))

    def update(self, t, hand_position):
        """Add one observed frame (time s, hand position m; NaN = occluded) and return the new state."""
        undecided = self._decision is None and not self._rejected
        state = super().update(t, hand_position)
        if state.t != float(t) or not undecided:  # skipped frame, or already decided / rejected
            self._fit = self._ratio(self._t_last) if self._active else math.nan
            return self._with_reject(state)
        self._fit = self._ratio(float(t))
        if self._fit > self.cum_reject_threshold:
            self._decision, self._rejected, self._reason = None, True, "fit"
        elif not math.isfinite(self._fit) or self._fit > self.hold_threshold:
            self._decision = None  # no decision before the statistic is known, nor while it is held
        return self._with_reject(state)

    def _with_reject(self, state):
        """``state`` (this frame's, scores and signals unchanged) with the fit, reject and decision of now."""
        state.fit, state.decision = float(self._fit), self._decision
        state.rejected, state.reject_reason = bool(self._rejected), self._reason
        return state


def build_fused_reject(library, p: dict, timing, frames, rollout_horizon) -> FusedRejectRecognizer:
    """The factory's builder of mode ``fused_reject`` (the fused mode's parameters plus the reject curve)."""
    from dmp_recognition.recognition.fusion import fused_arguments
    from dmp_recognition.recognition.modes import ModeError

    kwargs = fused_arguments(p, timing, frames, rollout_horizon, mode="fused_reject")
    try:
        return FusedRejectRecognizer(
            library,
            reject_curve=p["reject_curve"],
            reject_threshold=p["reject_threshold"],
            reject_min_frames=p["reject_min_frames"],
            hold_threshold=p["hold_threshold"],
            **kwargs,
        )
    except (RecognizerInputError, RejectCurveError) as exc:
        raise ModeError(f"mode 'fused_reject': {exc}") from None
