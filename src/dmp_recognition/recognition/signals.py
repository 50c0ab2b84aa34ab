"""Recognition signals, paper equation (7), and the Upsilon ratio decision rule.

Equation (7): ``rs_i = exp(-err_i) / sum_j exp(-err_j)``, a softmax of the negated cumulative errors,
computed stably by subtracting the smallest error first (finite for errors of 1e6 and beyond).

Decision: the highest signal wins once ``rs_1 / rs_2 > Upsilon``. Since rs_1 / rs_2 = exp(err_2 - err_1),
the rule is exactly ``err_2 - err_1 > ln(Upsilon)`` (0.642 for Upsilon = 1.9): it depends on the units of
the error and on summing (not averaging) it over frames.
"""

from __future__ import annotations

import math

import numpy as np


def recognition_signals(errors: np.ndarray) -> np.ndarray:
    """Equation (7): signals (same shape as ``errors``, summing to 1 along the last axis).

    Parameters
    ----------
    errors : array, shape (..., H)
        Cumulative errors of H hypotheses (paper mode: metres summed over frames).
    """
    e = np.asarray(errors, dtype=float)
    z = np.exp(e.min(axis=-1, keepdims=True) - e)  # == exp(-(e - min)) bit for bit (negation is exact)
    z /= z.sum(axis=-1, keepdims=True)
    return z


def top_two(errors: np.ndarray) -> tuple[int, float, float]:
    """Index of the smallest error, the smallest and the second smallest error."""
    e = np.asarray(errors, dtype=float)
    if e.shape[-1] < 2:
        return int(np.argmin(e)), float(e.min()), math.inf
    if e.shape[-1] <= 64:
        order = np.argsort(e)
        i1, i2 = order[0], order[1]
    else:
        part = np.argpartition(e, 1)
        i1, i2 = (part[0], part[1]) if e[part[0]] <= e[part[1]] else (part[1], part[0])
    return int(i1), float(e[i1]), float(e[i2])


def log_ratio(errors: np.ndarray) -> float:
    """``ln(rs_1 / rs_2) = err_2 - err_1`` (>= 0)."""
    _, e1, e2 = top_two(errors)
    return e2 - e1


def upsilon_rule(errors: np.ndarray, threshold: float) -> bool:
    """True when ``rs_1 / rs_2 > threshold``, evaluated as ``err_2 - err_1 > ln(threshold)``."""
    if threshold is None or not math.isfinite(threshold):
        return False
    if threshold < 1.0:
        raise ValueError(f"Upsilon must be >= 1 (a ratio of the highest to the second signal), got {threshold}")
    return log_ratio(errors) > math.log(threshold)


def first_decision_frame(errors_history: np.ndarray, threshold: float, valid: np.ndarray | None = None) -> int | None:
    """First frame index at which the Upsilon rule fires on an error history (offline, vectorised).

    Parameters
    ----------
    errors_history : array, shape (F, H)
        Cumulative errors after each frame.
    threshold : float
        Upsilon.
    valid : array of bool, shape (F,), optional
        Frames at which a decision may be taken (e.g. frames that were observed); default all.

    Returns
    -------
    int or None
        Frame index, or None when the rule never fires.
    """
    e = np.sort(np.asarray(errors_history, dtype=float), axis=1)
    if e.shape[1] < 2 or not math.isfinite(threshold):
        return None
    with np.errstate(invalid="ignore"):  # both best scores inf (no evidence yet, e.g. a baseline): nan, no decision
        fires = (e[:, 1] - e[:, 0]) > math.log(threshold)
    if valid is not None:
        fires &= np.asarray(valid, dtype=bool)
    idx = np.flatnonzero(fires)
    return int(idx[0]) if idx.size else None
