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

#: longest simulated time of one rollout, s: a frame later than this after onset is refused, never simulated
#: (an episode lasts at most ``segmentation.max_episode_duration``, 5 s by default)
DEFAULT_MAX_DURATION = 60.0


class RolloutLimitError(ValueError):
    """A frame lies beyond the longest rollout a policy simulates (a time jump): refused, never extended to."""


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
        Seconds simulated at onset and at each extension, whenever a frame arrives beyond the samples so far
        (a latency knob: a short one spreads the simulation over the episode; the samples are the same).
    substeps : int, optional (default: 1)
        RK4 steps per sample (see :mod:`dmp_recognition.dmp.rollout`).
    max_duration : float, optional (default: 60.0)
        Longest simulated time after onset, s: the rollout never grows beyond ``max_duration / dt + 1`` samples,
        and a frame later than that raises :class:`RolloutLimitError` (whatever the input's time stamps).
    """

    name = "open_loop"
    uses_velocity = False

    def __init__(
        self,
        dt: float = 1.0 / 30.0,
        horizon: float = 3.0,
        substeps: int = 1,
        max_duration: float = DEFAULT_MAX_DURATION,
    ) -> None:
        self.dt = float(dt)
        self.horizon = float(horizon)
        self.substeps = int(substeps)
        self.max_duration = float(max_duration)
        if not (
            self.dt > 0
            and np.isfinite(self.dt)
            and self.horizon > 0
            and self.max_duration > 0
            and np.isfinite(self.max_duration)
            and self.substeps >= 1
        ):
            raise ValueError(
                f"need dt > 0, horizon > 0, finite max_duration > 0 and substeps >= 1 (got dt={dt}, "
                f"horizon={horizon}, max_duration={max_duration}, substeps={substeps})"
            )
        #: most samples a rollout holds (onset sample included)
        self.max_samples = int(np.ceil(self.max_duration / self.dt)) + 2

    def start(self, library, t0, x0, v0, goals) -> None:
        from dmp_recognition.dmp.rollout import rollout

        self._rollout = rollout
        self.library = library
        self.t0 = float(t0)
        self.goals = np.asarray(goals, dtype=float)
        m, n, dim = len(library.behaviours_), self.goals.shape[0], self.goals.shape[1]
        # samples so far in buffers that double when full, so that an extension costs its own steps only
        cap = min(self._chunk_steps() + 1, self.max_samples)
        self._bx, self._bv = np.empty((cap, m, n, dim)), np.empty((cap, m, n, dim))
        self._bflat = np.empty((cap, m * n, dim))
        self._n = 1
        self._bx[0] = np.asarray(x0, float) - self.goals
        self._bv[0] = np.asarray(v0, float)
        self._bflat[0] = (self._bx[0] + self.goals[None]).reshape(m * n, dim)
        self._extend(1 + self._chunk_steps())

    def _chunk_steps(self) -> int:
        """Samples simulated per extension: ``horizon`` seconds, at least one."""
        return max(1, int(np.ceil(min(self.horizon, self.max_duration) / self.dt)))

    @property
    def _flat(self) -> np.ndarray:
        return self._bflat[: self._n]

    def _extend(self, needed: int) -> None:
        """Simulate until at least ``needed`` samples exist (by ``horizon`` seconds at a time, at most
        ``max_samples``), continuing from the last sample: the same steps as one long rollout."""
        lib = self.library
        have = self._n
        steps = min(max(needed - have, self._chunk_steps()), self.max_samples - have)
        if steps <= 0:
            return
        if have + steps > self._bx.shape[0]:
            cap = min(max(2 * self._bx.shape[0], have + steps), self.max_samples)
            for name in ("_bx", "_bv", "_bflat"):
                old = getattr(self, name)
                new = np.empty((cap,) + old.shape[1:])
                new[:have] = old[:have]
                setattr(self, name, new)
        xs, vs = self._rollout(
            lib.stacked, self._bx[have - 1], self._bv[have - 1], steps, self.dt, lib.K, lib.D, self.substeps
        )
        self._bx[have : have + steps] = xs[1:]
        self._bv[have : have + steps] = vs[1:]
        m, n, dim = self._bx.shape[1:]
        self._bflat[have : have + steps] = (xs[1:] + self.goals[None, None]).reshape(steps, m * n, dim)
        self._n = have + steps

    def positions_at(self, t: float) -> np.ndarray:
        """Simulated positions of all hypotheses at time ``t`` (s), shape (H, D), metres.

        Raises :class:`RolloutLimitError` for a time before onset or more than ``max_duration`` after it.
        """
        elapsed = float(t) - self.t0
        if not (0.0 <= elapsed <= self.max_duration):
            raise RolloutLimitError(
                f"frame at {elapsed:.6g} s after onset is outside the rollout "
                f"(0 to {self.max_duration:g} s): a time jump, not simulated"
            )
        k = elapsed / self.dt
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
