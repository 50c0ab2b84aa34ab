"""The transformation system of the modified DMP: paper equation (1) and the forcing targets, equation (5).

Equation (1), with the phase variable s replaced by the state z = [x, xdot] (paper section 3.3) and
object-centred coordinates (goal g = 0)::

    xddot = K (g - x) - D xdot + K f(z; w)

Equation (5), the forcing target a demonstration implies::

    f(t) = (xddot(t) - K (g - x(t)) + D xdot(t)) / K

K = 10 and D = 2 sqrt(10) (critically damped) are the paper's values.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_K = 10.0
DEFAULT_D = 2.0 * math.sqrt(DEFAULT_K)


def dmp_acceleration(
    x: np.ndarray, v: np.ndarray, f: np.ndarray, K: float = DEFAULT_K, D: float = DEFAULT_D, g: np.ndarray | float = 0.0
) -> np.ndarray:
    """Equation (1): acceleration of the transformation system.

    Parameters
    ----------
    x, v : array, shape (..., D)
        Position (m) and velocity (m/s), object-centred.
    f : array, shape (..., D)
        Forcing term (m), the output of the learned network f(z; w).
    K : float, optional (default: 10)
        Spring constant, 1/s^2.
    D : float, optional (default: 2 sqrt(10))
        Damping coefficient, 1/s.
    g : array or float, optional (default: 0)
        Goal position; 0 in object-centred coordinates.

    Returns
    -------
    a : array, shape (..., D)
        Acceleration, m/s^2.
    """
    return K * (g - x) - D * v + K * f


def forcing_targets(
    x: np.ndarray, v: np.ndarray, a: np.ndarray, K: float = DEFAULT_K, D: float = DEFAULT_D, g: np.ndarray | float = 0.0
) -> np.ndarray:
    """Equation (5): forcing term that makes equation (1) reproduce a demonstration.

    Parameters
    ----------
    x, v, a : array, shape (T, D)
        Demonstrated position (m), velocity (m/s), acceleration (m/s^2), object-centred.

    Returns
    -------
    f : array, shape (T, D)
        Forcing targets (m); ``dmp_acceleration(x, v, f) == a``.
    """
    return (a - K * (g - x) + D * v) / K
