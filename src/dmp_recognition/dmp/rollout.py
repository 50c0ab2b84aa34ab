"""Batched integration of equation (1) for many hypotheses at once.

Integration scheme: classical 4th-order Runge-Kutta on the first-order system (x, v), with ``substeps``
RK4 steps of ``dt / substeps`` per output sample. At the mocap rate (dt = 1/30 s) and K = 10 the spring's
natural frequency is sqrt(10) rad/s, so omega * dt ~ 0.1 and RK4's local error is ~1e-7 of the state;
the default ``substeps=1`` keeps 4 forcing evaluations per frame. Every hypothesis (behaviour i, object j)
is integrated in the object frame of object j; all m x n are advanced together by one batched evaluation
of the m forcing networks (:class:`~dmp_recognition.dmp.network.StackedForcing`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dmp_recognition.dmp.dynamics import DEFAULT_D, DEFAULT_K, dmp_acceleration


def rk4_step(
    forcing, x: np.ndarray, u: np.ndarray, h, K: float = DEFAULT_K, D: float = DEFAULT_D
) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of equation (1) (``h`` may be an array: per-hypothesis step).

    Parameters
    ----------
    forcing : callable
        Maps z of shape (m, N, 2D) to f (m, N, D) (a :class:`~dmp_recognition.dmp.network.StackedForcing`).
    x, u : array, shape (m, N, D)
        Object-centred position (m) and nominal velocity (m per nominal second).
    h : float or array broadcastable to (m, N, 1)
        Nominal step, s (``tempo * dt``).
    K, D : float
        Spring and damping of equation (1).

    Returns
    -------
    x, u : arrays, shape (m, N, D)
        State after the step.
    """

    def acc(xx, vv):
        return dmp_acceleration(xx, vv, forcing(np.concatenate([xx, vv], axis=-1)), K, D)

    a1 = acc(x, u)
    x2, v2 = x + 0.5 * h * u, u + 0.5 * h * a1
    a2 = acc(x2, v2)
    x3, v3 = x + 0.5 * h * v2, u + 0.5 * h * a2
    a3 = acc(x3, v3)
    x4, v4 = x + h * v3, u + h * a3
    a4 = acc(x4, v4)
    return x + (h / 6.0) * (u + 2 * v2 + 2 * v3 + v4), u + (h / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)


def rollout(
    forcing: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    v0: np.ndarray,
    steps: int,
    dt: float,
    K: float = DEFAULT_K,
    D: float = DEFAULT_D,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate equation (1) for a batch of hypotheses.

    Parameters
    ----------
    forcing : callable
        Maps z of shape (m, N, 2D) to f of shape (m, N, D); row i uses behaviour i's network.
    x0, v0 : array, shape (m, N, D)
        Initial object-centred positions (m) and velocities (m/s).
    steps : int
        Number of output samples after the initial one.
    dt : float
        Output sampling period, seconds.
    K, D : float, optional
        Spring and damping constants of equation (1).
    substeps : int, optional (default: 1)
        RK4 steps per output sample.

    Returns
    -------
    xs, vs : arrays, shape (steps + 1, m, N, D)
        Positions and velocities at t0, t0 + dt, ..., t0 + steps dt (object-centred).
    """
    x = np.array(x0, dtype=float)
    v = np.array(v0, dtype=float)
    if x.ndim != 3 or x.shape != v.shape:
        raise ValueError(f"x0 and v0 must both have shape (m, N, D), got {x.shape} and {v.shape}")
    if steps < 0 or dt <= 0 or substeps < 1:
        raise ValueError("need steps >= 0, dt > 0 and substeps >= 1")
    xs = np.empty((steps + 1,) + x.shape)
    vs = np.empty_like(xs)
    xs[0], vs[0] = x, v
    h = dt / substeps
    for k in range(steps):
        for _ in range(substeps):
            x, v = rk4_step(forcing, x, v, h, K, D)
        xs[k + 1], vs[k + 1] = x, v
    return xs, vs
