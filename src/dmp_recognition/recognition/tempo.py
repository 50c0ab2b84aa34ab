"""Tempo adaptation: time-scaled integration of equation (1) and the per-hypothesis tempo estimate.

A learned autonomous DMP ``xddot = F(x, xdot)`` fixes the speed of a behaviour. A person performing the same
behaviour ``s`` times faster follows ``y(t) = x(s t)``, which satisfies ``yddot = s^2 F(y, ydot / s)``. We
integrate in *nominal* coordinates: position ``x`` and nominal velocity ``u = ydot / s`` (what the network
was trained on), with the nominal step ``h = s * dt`` for a real-time step ``dt``. Every hypothesis may have
its own ``s`` (a small grid per hypothesis, see :class:`~dmp_recognition.recognition.reanchored.ReanchoredRollout`),
so ``h`` broadcasts over the batch. :func:`~dmp_recognition.dmp.rollout.rk4_step` (shared with
:func:`dmp_recognition.dmp.rollout.rollout`) takes such an ``h``.

The tempo estimate of a hypothesis is the grid value with the smallest accumulated score, refined by a
parabola through the neighbouring grid points in log-tempo (:func:`estimate_tempo`).
"""

from __future__ import annotations

import numpy as np

from dmp_recognition.dmp.dynamics import DEFAULT_D, DEFAULT_K, dmp_acceleration
from dmp_recognition.dmp.rollout import rk4_step

DEFAULT_TEMPOS = (0.7, 0.85, 1.0, 1.2, 1.4)  # time-scales of the tempo mode's grid (people are 0.7-1.4x)


class TempoError(ValueError):
    """Invalid tempo grid (must be positive, finite, strictly increasing)."""


def check_tempos(tempos) -> np.ndarray:
    """Validated tempo grid as a float array (shape (S,), dimensionless time-scales)."""
    s = np.atleast_1d(np.asarray(tempos, dtype=float))
    if s.ndim != 1 or s.size == 0 or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise TempoError(f"tempos must be a non-empty list of positive numbers, got {tempos!r}")
    if s.size > 1 and np.any(np.diff(s) <= 0):
        raise TempoError(f"tempos must be strictly increasing, got {list(s)}")
    return s


def midpoint_step(
    forcing, x: np.ndarray, u: np.ndarray, h, K: float = DEFAULT_K, D: float = DEFAULT_D
) -> tuple[np.ndarray, np.ndarray]:
    """One explicit midpoint (RK2) step: half the forcing evaluations of :func:`rk4_step` (same arguments)."""
    a1 = dmp_acceleration(x, u, forcing(np.concatenate([x, u], axis=-1)), K, D)
    xm, vm = x + 0.5 * h * u, u + 0.5 * h * a1
    am = dmp_acceleration(xm, vm, forcing(np.concatenate([xm, vm], axis=-1)), K, D)
    return x + h * vm, u + h * am


INTEGRATORS = {"rk4": rk4_step, "midpoint": midpoint_step}


def estimate_tempo(tempos: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """Tempo estimate of each hypothesis from its accumulated score per grid tempo.

    Parameters
    ----------
    tempos : array, shape (S,)
        Grid of time-scales.
    scores : array, shape (H, S)
        Accumulated score (lower is better) of each hypothesis at each tempo.

    Returns
    -------
    array, shape (H,)
        Time-scale of the best grid point, refined by a parabola in log-tempo through it and its two
        neighbours (clipped to the neighbours); the grid point itself at the grid ends.
    """
    s = np.log(check_tempos(tempos))
    sc = np.atleast_2d(np.asarray(scores, dtype=float))
    best = np.argmin(sc, axis=1)
    out = s[best].copy()
    for h, b in enumerate(best):
        if 0 < b < s.size - 1:
            x0, x1, x2 = s[b - 1], s[b], s[b + 1]
            y0, y1, y2 = sc[h, b - 1], sc[h, b], sc[h, b + 1]
            den = (x0 - x1) * (x0 - x2) * (x1 - x2)
            a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
            bb = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
            if a > 0:
                out[h] = float(np.clip(-bb / (2 * a), x0, x2))
    return np.exp(out)
