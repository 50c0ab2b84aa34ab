"""Rollout policies: which simulated positions are compared with each observed frame.

Interface (replaceable part of the recognizer):

- :meth:`RolloutPolicy.start` is called at motion onset with the library, the observed initial state and
  the object positions;
- :meth:`RolloutPolicy.predict` is called at every observed frame with its time and observed state and
  returns ``(predicted (H, D), lead_frames)`` for the hypotheses, or None when no prediction is due.

Paper mode is :class:`OpenLoopFromOnset`: every behaviour is simulated on every object once, from the
onset state, and each frame is compared with the simulation at the same elapsed time.
"""

from __future__ import annotations

import numpy as np


class RolloutPolicy:
    """Base class of rollout policies (see the module docstring).

    ``uses_velocity``: whether :meth:`predict` needs the observed velocity (the recognizer then estimates it
    causally at every frame; paper mode does not need it).
    """

    name = "base"
    uses_velocity = True

    def start(self, library, t0: float, x0: np.ndarray, v0: np.ndarray, goals: np.ndarray) -> None:
        """Begin an episode at time ``t0`` (s) from position ``x0`` (m) and velocity ``v0`` (m/s).

        ``goals`` has shape (n, D): object centres in metres.
        """
        raise NotImplementedError

    def predict(self, t: float, x: np.ndarray, v: np.ndarray | None):
        """Predictions due at time ``t`` for the observed state (x, v); see the module docstring."""
        raise NotImplementedError


class OpenLoopFromOnset(RolloutPolicy):
    """Paper mode: one open-loop rollout of all m x n hypotheses from the onset state.

    Parameters
    ----------
    dt : float, optional (default: 1/30)
        Rollout sampling period, s (the mocap period; frames between samples are linearly interpolated).
    horizon : float, optional (default: 3.0)
        Initial rollout length, s; extended by ``horizon`` whenever a frame arrives beyond it.
    substeps : int, optional (default: 1)
        RK4 steps per sample (see :mod:`dmp_recognition.dmp.rollout`).
    """

    name = "open_loop"
    uses_velocity = False

    def __init__(self, dt: float = 1.0 / 30.0, horizon: float = 3.0, substeps: int = 1) -> None:
        self.dt = float(dt)
        self.horizon = float(horizon)
        self.substeps = int(substeps)

    def start(self, library, t0, x0, v0, goals) -> None:
        from dmp_recognition.dmp.rollout import rollout

        self._rollout = rollout
        self.library = library
        self.t0 = float(t0)
        self.goals = np.asarray(goals, dtype=float)
        m, n, dim = len(library.behaviours_), self.goals.shape[0], self.goals.shape[1]
        steps = max(1, int(np.ceil(self.horizon / self.dt)))
        xr = np.broadcast_to(np.asarray(x0, float) - self.goals, (m, n, dim))
        vr = np.broadcast_to(np.asarray(v0, float), (m, n, dim))
        xs, vs = rollout(library.stacked, xr, vr, steps, self.dt, library.K, library.D, self.substeps)
        self._xs_rel, self._vs_rel = xs, vs
        self._flat = (xs + self.goals[None, None]).reshape(xs.shape[0], m * n, dim)

    def _extend(self, needed: int) -> None:
        lib = self.library
        steps = max(needed - (self._xs_rel.shape[0] - 1), int(np.ceil(self.horizon / self.dt)))
        xs, vs = self._rollout(lib.stacked, self._xs_rel[-1], self._vs_rel[-1], steps, self.dt, lib.K, lib.D,
                               self.substeps)
        self._xs_rel = np.concatenate([self._xs_rel, xs[1:]])
        self._vs_rel = np.concatenate([self._vs_rel, vs[1:]])
        m, n, dim = self._xs_rel.shape[1:]
        self._flat = (self._xs_rel + self.goals[None, None]).reshape(self._xs_rel.shape[0], m * n, dim)

    def positions_at(self, t: float) -> np.ndarray:
        """Simulated positions of all hypotheses at time ``t`` (s), shape (H, D), metres."""
        k = (t - self.t0) / self.dt
        i = int(k)
        w = k - i
        if w > 1.0 - 1e-6:
            i, w = i + 1, 0.0
        if i + 1 >= self._flat.shape[0]:
            self._extend(i + 2)
        if w < 1e-6:
            return self._flat[i]
        return self._flat[i] + w * (self._flat[i + 1] - self._flat[i])

    @property
    def trajectories(self) -> np.ndarray:
        """All simulated positions so far, shape (S, H, D), sampled every ``dt`` from onset (metres)."""
        return self._flat

    def predict(self, t, x, v):
        return self.positions_at(t), int(round((t - self.t0) / self.dt))
