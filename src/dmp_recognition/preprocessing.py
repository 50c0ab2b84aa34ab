"""Preprocessing of demonstrations and observed motion: gap filling, smoothing differentiation, speed
trimming, motion segmentation and the object-centred transform (paper sections 3.3 and 4.2).

Differentiator
--------------
Raw finite differences of 30 Hz motion capture are noisy (sub-millimetre marker noise becomes ~2 cm/s of
velocity noise and ~1 m/s^2 of acceleration noise). Offline we use a Savitzky-Golay filter
(:func:`scipy.signal.savgol_filter`): a local cubic polynomial fitted by least squares over a window of
``window_s`` seconds (default 0.2 s = 7 frames at 30 Hz), differentiated analytically. It is zero-phase
(non-causal), so it does not delay velocity. Online, only past frames exist: :class:`CausalVelocityEstimator`
fits a local quadratic to the last frames and evaluates its derivative at the newest one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

DEFAULT_SPEED_THRESHOLD = 0.05  # m/s, the paper's trimming threshold
DEFAULT_SMOOTHING_WINDOW = 0.2  # s
VELOCITY_WINDOW_FRAMES = 5  # frames of the causal velocity fit at a model's own rate (0.17 s at 30 Hz)
RATE_TOLERANCE = 0.05  # relative difference of two frame rates taken as the same rate


class PreprocessingError(ValueError):
    """Input to a preprocessing step has the wrong shape, is empty or cannot be processed."""


def _check_tx(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1:
        raise PreprocessingError(f"t must be 1-D, got shape {t.shape}")
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise PreprocessingError(f"x must have shape (T, D) with T = len(t) = {t.shape[0]}, got {x.shape}")
    if t.shape[0] == 0:
        raise PreprocessingError("empty trajectory")
    if not np.all(np.isfinite(t)):
        raise PreprocessingError("t contains non-finite values")
    if t.shape[0] > 1 and np.any(np.diff(t) <= 0):
        raise PreprocessingError("t must be strictly increasing")
    return t, x


def fill_gaps(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolate frames whose position is NaN (occlusion).

    Parameters
    ----------
    t : array, shape (T,)
        Times in seconds, strictly increasing.
    x : array, shape (T, D)
        Positions; rows with any NaN are treated as missing.

    Returns
    -------
    filled : array, shape (T, D)
        Positions with missing rows interpolated (held constant before the first / after the last valid row).
    valid : array of bool, shape (T,)
        True where the frame was observed.
    """
    t, x = _check_tx(t, x)
    valid = np.all(np.isfinite(x), axis=1)
    if not valid.any():
        raise PreprocessingError("trajectory has no valid (finite) frame")
    if valid.all():
        return x.copy(), valid
    filled = np.empty_like(x)
    for d in range(x.shape[1]):
        filled[:, d] = np.interp(t, t[valid], x[valid, d])
    return filled, valid


def uniform_dt(t: np.ndarray, rtol: float = 0.05) -> float:
    """Sampling period of ``t`` (s); raises if the sampling is not uniform within ``rtol``."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise PreprocessingError("need at least two samples to know the sampling period")
    dts = np.diff(t)
    dt = float(np.median(dts))
    if dt <= 0 or np.max(np.abs(dts - dt)) > rtol * dt:
        raise PreprocessingError(f"sampling is not uniform (dt from {dts.min():.4g} to {dts.max():.4g} s)")
    return dt


def measured_rate(t: np.ndarray) -> float:
    """Frame rate (Hz) of uniformly sampled times ``t`` (s): 1 / the median period; raises
    :class:`PreprocessingError` when the sampling is not uniform."""
    return 1.0 / uniform_dt(t)


def stream_rate(trials, declared: float | None = None) -> float:
    """Frame rate (Hz) of a set of trials: measured from their timestamps (median over the trials) and, when
    ``declared`` (a manifest's ``rate_hz``) is given, checked against it within :data:`RATE_TOLERANCE`."""
    rates = [measured_rate(tr.t) for tr in trials if len(tr.t) > 1]
    if not rates:
        raise PreprocessingError("no trial with two frames: the frame rate cannot be measured")
    rate = float(np.median(rates))
    if declared is not None and abs(rate - float(declared)) > RATE_TOLERANCE * float(declared):
        raise PreprocessingError(
            f"the manifest says rate_hz {float(declared):g} but the timestamps are sampled at "
            f"{rate:.4g} Hz: fix rate_hz"
        )
    return float(declared) if declared is not None else rate


def differentiate(
    t: np.ndarray, x: np.ndarray, window_s: float = DEFAULT_SMOOTHING_WINDOW, polyorder: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed position, velocity and acceleration by a Savitzky-Golay differentiator.

    Parameters
    ----------
    t : array, shape (T,)
        Uniformly sampled times, seconds.
    x : array, shape (T, D)
        Positions, metres (NaN rows are interpolated first, see :func:`fill_gaps`).
    window_s : float, optional (default: 0.2)
        Length of the fitting window, seconds; rounded to an odd number of samples >= polyorder + 2.
    polyorder : int, optional (default: 3)
        Degree of the local polynomial.

    Returns
    -------
    x_s, v, a : arrays, shape (T, D)
        Smoothed position (m), velocity (m/s) and acceleration (m/s^2).
    """
    t, x = _check_tx(t, x)
    x, _ = fill_gaps(t, x)
    T = t.shape[0]
    if T < polyorder + 2:
        raise PreprocessingError(f"trajectory too short to differentiate ({T} samples, need {polyorder + 2})")
    dt = uniform_dt(t)
    win = int(round(window_s / dt))
    win = max(win, polyorder + 2)
    if win % 2 == 0:
        win += 1
    if win > T:
        win = T if T % 2 == 1 else T - 1
    if win <= polyorder:
        raise PreprocessingError(f"trajectory too short for a window of {window_s} s")
    kw = dict(window_length=win, polyorder=polyorder, axis=0, mode="interp")
    x_s = savgol_filter(x, deriv=0, **kw)
    v = savgol_filter(x, deriv=1, delta=dt, **kw)
    a = savgol_filter(x, deriv=2, delta=dt, **kw)
    return x_s, v, a


def speed(t: np.ndarray, x: np.ndarray, window_s: float = DEFAULT_SMOOTHING_WINDOW) -> np.ndarray:
    """Smoothed speed |v| (m/s), shape (T,)."""
    _, v, _ = differentiate(t, x, window_s=window_s)
    return np.linalg.norm(v, axis=1)


def trim_by_speed(
    t: np.ndarray, x: np.ndarray, threshold: float = DEFAULT_SPEED_THRESHOLD, window_s: float = DEFAULT_SMOOTHING_WINDOW
) -> tuple[int, int]:
    """Indices ``(start, stop)`` of the motion around the speed peak, trimmed with a speed threshold.

    ``x[start:stop]`` is the run of frames with speed above ``threshold`` (m/s) that contains the peak speed:
    the paper truncates recordings at start and end with 0.05 m/s. Anchoring at the peak keeps a tremor
    spike in the rests (or a filter edge effect) from being taken for the onset. Raises
    :class:`PreprocessingError` if the speed never exceeds the threshold.
    """
    s = speed(t, x, window_s=window_s)
    peak = int(np.argmax(s))
    if s[peak] <= threshold:
        raise PreprocessingError(f"speed never exceeds the threshold {threshold} m/s (max {s[peak]:.4g})")
    below_before = np.flatnonzero(s[:peak] <= threshold)
    below_after = np.flatnonzero(s[peak:] <= threshold)
    start = int(below_before[-1]) + 1 if below_before.size else 0
    stop = peak + int(below_after[0]) if below_after.size else s.shape[0]
    return start, stop


def segment_motions(
    t: np.ndarray,
    x: np.ndarray,
    threshold: float = DEFAULT_SPEED_THRESHOLD,
    min_rest_s: float = 0.3,
    min_motion_s: float = 0.3,
    window_s: float = DEFAULT_SMOOTHING_WINDOW,
) -> list[tuple[int, int]]:
    """Split a long recording into motions separated by rests.

    A motion is a run of frames with speed above ``threshold`` (m/s); runs separated by less than
    ``min_rest_s`` seconds of rest are merged; runs shorter than ``min_motion_s`` seconds are dropped.

    Returns
    -------
    list of (start, stop)
        Frame index ranges, ``x[start:stop]`` being one motion.
    """
    s = speed(t, x, window_s=window_s)
    moving = s > threshold
    edges = np.diff(np.concatenate([[0], moving.astype(int), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    runs: list[list[int]] = []
    for a, b in zip(starts, stops):
        if runs and t[a] - t[runs[-1][1] - 1] < min_rest_s:
            runs[-1][1] = int(b)
        else:
            runs.append([int(a), int(b)])
    return [(a, b) for a, b in runs if t[b - 1] - t[a] >= min_motion_s]


def to_object_frame(x: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Object-centred positions ``x - goal`` (so the goal is the origin, g = 0 in eq. 1)."""
    x = np.asarray(x, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if goal.shape[-1] != x.shape[-1]:
        raise PreprocessingError(f"goal dimension {goal.shape[-1]} does not match positions {x.shape[-1]}")
    if not np.all(np.isfinite(goal)):
        raise PreprocessingError("object (goal) position contains NaN or inf")
    return x - goal


@dataclass
class CausalVelocityEstimator:
    """Online velocity from past frames only: least-squares polynomial over the last ``window`` frames,
    differentiated at the newest frame.

    Parameters
    ----------
    window : int, optional (default: 5)
        Number of most recent valid frames used (5 frames = 0.13 s at 30 Hz).
    degree : int, optional (default: 2)
        2 (quadratic) follows an accelerating hand without lag; 1 (straight line) is about 5x less noisy at
        rest but lags during acceleration (used for onset detection).
    """

    window: int = VELOCITY_WINDOW_FRAMES
    degree: int = 2

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget all frames."""
        self._t: list[float] = []
        self._x: list[np.ndarray] = []

    def push(self, t: float, x: np.ndarray) -> None:
        """Add a frame (time s, position m); NaN positions are ignored."""
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return
        self._t.append(float(t))
        self._x.append(x.copy())
        if len(self._t) > self.window:
            del self._t[0]
            del self._x[0]

    def velocity(self) -> np.ndarray | None:
        """Velocity (m/s) at the newest frame, or None with fewer than two frames."""
        n = len(self._t)
        if n < 2:
            return None
        tt = np.asarray(self._t) - self._t[-1]
        xx = np.asarray(self._x)
        deg = self.degree if n >= self.degree + 2 else 1
        V = np.vander(tt, deg + 1)  # columns t^deg ... t^0
        coef, *_ = np.linalg.lstsq(V, xx, rcond=None)
        return coef[-2].copy()  # derivative at t = 0 is the linear coefficient
