"""Re-anchored prediction: from every observed state, every hypothesis predicts ``horizon`` frames ahead.

The paper (section 3.4) rolls each hypothesis out once, open-loop, from the onset state, so late frames are
dominated by the drift of the learned autonomous DMP away from the human's motion. Here, at every observed
frame k, each hypothesis (behaviour i, object j, and tempo s when a tempo grid is given) is started from the
observed state (position, causal velocity estimate) and integrated forward; its prediction of frame k + l is
compared with the observation when frame k + l arrives, for the leads l = 1..H (``leads="all"``) or only
l = H (``leads="last"``). Several predictions therefore mature at each frame.

Implementation: a pipeline of H in-flight predictions per hypothesis. Each frame advances all of them by one
step in a single batched evaluation of the m forcing networks (``m x (H n S)`` states), compares the matured
ones, frees those of lead H and starts a new one from the observed state. The per-frame cost is one RK4 step
(4 network evaluations) of ``H n S`` states per behaviour, independent of the elapsed time.

Occluded frames: the pipeline advances by ``round((t - t_prev) / dt)`` steps, so predictions keep their time
grid; predictions that would pass lead H during a gap expire unscored.
"""

from __future__ import annotations

import numpy as np

from dmp_recognition.recognition.rollout_policies import RolloutPolicy
from dmp_recognition.recognition.tempo import INTEGRATORS, check_tempos


class ReanchoredError(ValueError):
    """Invalid parameters of a re-anchored rollout."""


class ReanchoredRollout(RolloutPolicy):
    """Predict ``horizon`` frames ahead from every observed state (see the module docstring).

    Parameters
    ----------
    horizon : int, optional (default: 10)
        H, frames predicted ahead (10 frames = 0.33 s at 30 Hz).
    leads : {"all", "last"}, optional (default: "all")
        Score every lead 1..H (H predictions mature per frame) or only lead H.
    dt : float, optional (default: 1/30)
        Step = mocap period, s.
    tempos : sequence of float, optional (default: (1.0,))
        Time-scales per hypothesis (tempo adaptation, :mod:`~dmp_recognition.recognition.tempo`); (1.0,) is
        the learned speed.
    integrator : {"rk4", "midpoint"}, optional (default: "rk4")
        Integration scheme per step (midpoint = half the forcing evaluations).

    Notes
    -----
    :meth:`predict` returns ``(predicted, lead)`` with ``predicted`` of shape (L, m n, S, D) (world frame,
    metres) for the L predictions maturing now and ``lead`` of shape (L,) (frames ahead), or None.
    """

    name = "reanchored"

    def __init__(self, horizon: int = 10, leads: str = "all", dt: float = 1.0 / 30.0, tempos=(1.0,),
                 integrator: str = "rk4") -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ReanchoredError(f"horizon must be a positive whole number of frames, got {horizon!r}")
        if leads not in ("all", "last"):
            raise ReanchoredError(f"leads must be 'all' or 'last', got {leads!r}")
        if not dt > 0:
            raise ReanchoredError(f"dt must be > 0 s, got {dt!r}")
        if integrator not in INTEGRATORS:
            raise ReanchoredError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        self.horizon = int(horizon)
        self.leads = leads
        self.dt = float(dt)
        self.tempos = check_tempos(tempos)
        self.integrator = integrator
        self._step = INTEGRATORS[integrator]

    def start(self, library, t0, x0, v0, goals) -> None:
        self.library = library
        self.forcing = library.stacked
        self.goals = np.asarray(goals, dtype=float)
        m, n, dim = len(library.behaviours_), self.goals.shape[0], self.goals.shape[1]
        H, S = self.horizon, self.tempos.size
        self.m, self.n, self.dim = m, n, dim
        self._x = np.zeros((m, H, n, S, dim))  # object-centred positions of the in-flight predictions
        self._u = np.zeros_like(self._x)  # nominal velocities (velocity / tempo)
        self._age = np.full(H, -1, dtype=int)  # frames since each slot was started; -1 = free
        self._h = np.broadcast_to((self.tempos * self.dt)[None, None, None, :, None], (1, H, n, S, 1)
                                  ).reshape(1, H * n * S, 1).copy()
        self._t = float(t0)
        self._spawn(np.asarray(x0, float), np.asarray(v0, float))

    def _spawn(self, x: np.ndarray, v: np.ndarray) -> None:
        free = np.flatnonzero(self._age < 0)
        k = int(free[0]) if free.size else int(np.argmax(self._age))
        self._x[:, k] = (x[None, :] - self.goals)[None, :, None, :]
        self._u[:, k] = (v[None, None, :] / self.tempos[:, None])[None, None]
        self._age[k] = 0

    def _advance(self, steps: int) -> None:
        m, H, n, S, dim = self._x.shape
        active = self._age >= 0
        if steps <= 0 or not active.any():
            return
        if steps > H:
            self._age[:] = -1
            return
        x = self._x.reshape(m, H * n * S, dim)
        u = self._u.reshape(m, H * n * S, dim)
        for _ in range(steps):
            x, u = self._step(self.forcing, x, u, self._h, self.library.K, self.library.D)
            self._age[self._age >= 0] += 1
            self._age[self._age > H] = -1
        self._x = x.reshape(m, H, n, S, dim)
        self._u = u.reshape(m, H, n, S, dim)

    def predict(self, t, x, v):
        steps = max(1, int(round((float(t) - self._t) / self.dt)))
        self._advance(steps)
        self._t = float(t)
        due = self._age >= 1 if self.leads == "all" else self._age == self.horizon
        out = None
        if due.any():
            idx = np.flatnonzero(due)
            world = self._x[:, idx] + self.goals[None, None, :, None, :]  # (m, L, n, S, D)
            pred = np.moveaxis(world, 1, 0).reshape(idx.size, self.m * self.n, self.tempos.size, self.dim)
            out = (pred, self._age[idx].copy())
        self._age[self._age >= self.horizon] = -1
        if v is not None:
            self._spawn(np.asarray(x, float), np.asarray(v, float))
        return out
