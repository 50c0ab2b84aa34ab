"""Re-anchored prediction: from every observed state, every hypothesis predicts ``horizon`` frames ahead.

The paper (section 3.4) rolls each hypothesis out once, open-loop, from the onset state, so late frames are
dominated by the drift of the learned autonomous DMP away from the human's motion. Here, at every observed
frame k, each hypothesis (behaviour i, object j, and tempo s when a tempo grid is given) is started from the
observed state (position, causal velocity estimate) and integrated forward; its prediction of frame k + l is
compared with the observation when frame k + l arrives, for the leads l = 1..H (``leads="all"``) or only
l = H (``leads="last"``). Several predictions therefore mature at each frame.

Implementation: a pipeline of H in-flight predictions per hypothesis. Each frame advances all of them by one
step in a single batched evaluation of the m forcing networks (``m x (H n S)`` states, component-major so that
the arithmetic runs over contiguous rows; :class:`FusedStepper`), compares the matured ones, frees those of
lead H and starts a new one from the observed state: the predictions continue, they are not recomputed. The
per-frame cost is one integration step (4 network evaluations with RK4, 2 with the midpoint rule) of ``H n S``
states per behaviour, independent of the elapsed time.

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

    def __init__(
        self, horizon: int = 10, leads: str = "all", dt: float = 1.0 / 30.0, tempos=(1.0,), integrator: str = "rk4"
    ) -> None:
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
        # joint state of the in-flight predictions, component-major (m, 2D, H, n, S): object-centred positions (m)
        # and nominal velocities (velocity / tempo, m/s); ``_y`` (m, H, n, S, 2D), ``_x`` and ``_u`` are views
        self._yc = np.zeros((m, 2 * dim, H, n, S))
        self._y = self._yc.transpose(0, 2, 3, 4, 1)
        self._x, self._u = self._y[..., :dim], self._y[..., dim:]
        self._age = np.full(H, -1, dtype=int)  # frames since each slot was started; -1 = free
        self._h = (
            np.broadcast_to((self.tempos * self.dt)[None, None, None, :, None], (1, H, n, S, 1))
            .reshape(1, H * n * S, 1)
            .copy()
        )
        self._stepper = FusedStepper(self.forcing, m, H * n * S, dim, self._h, library.K, library.D, self.integrator)
        self._goals_b = self.goals[None, None, :, None, :]  # (1, 1, n, 1, D) for the world-frame output
        self._goals_t = self.goals.T.copy()  # (D, n)
        self._t = float(t0)
        self._spawn(np.asarray(x0, float), np.asarray(v0, float))

    def _spawn(self, x: np.ndarray, v: np.ndarray) -> None:
        """Start a prediction from the observed position ``x`` (m) and velocity ``v`` (m/s) in a free slot (the
        oldest one when none is free)."""
        age = self._age
        free = np.flatnonzero(age < 0)
        k = int(free[0]) if free.size else int(np.argmax(age))
        d = self.dim
        slot = self._yc[:, :, k]  # (m, 2D, n, S)
        slot[:, :d] = (x[:, None] - self._goals_t)[None, :, :, None]
        slot[:, d:] = (v[:, None] / self.tempos)[None, :, None, :]
        age[k] = 0

    def _advance(self, steps: int) -> None:
        m, H, n, S, dim2 = self._y.shape
        age = self._age
        if steps <= 0 or age.max() < 0:
            return
        if steps > H:
            age[:] = -1
            return
        y = self._yc.reshape(m, dim2, H * n * S)
        for _ in range(steps):
            self._stepper.step_components(y)  # in place
            age[age >= 0] += 1
            age[age > H] = -1

    def _mature(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance the pipeline to time ``t`` (s); the slots whose predictions are due now and their leads
        (frames), and free the slots of lead H."""
        steps = max(1, int(round((float(t) - self._t) / self.dt)))
        self._advance(steps)
        self._t = float(t)
        age = self._age
        idx = np.flatnonzero(age >= 1 if self.leads == "all" else age == self.horizon)
        lead = age[idx]
        age[age >= self.horizon] = -1
        return idx, lead

    def predict(self, t, x, v):
        idx, lead = self._mature(t)
        out = None
        if idx.size:
            world = self._x[:, idx] + self._goals_b  # (m, L, n, S, D)
            pred = world.transpose(1, 0, 2, 3, 4).reshape(idx.size, self.m * self.n, self.tempos.size, self.dim)
            out = (pred, lead)
        if v is not None:
            self._spawn(np.asarray(x, float), np.asarray(v, float))
        return out

    def predict_distances(self, t, x, v):
        """:meth:`predict` followed by the Euclidean error of paper equation (6): ``(distance (L, m n, S), lead
        (L,))`` with the distances (m) between the L predictions due now and the observed position ``x``, or
        None. The same operations as :class:`~dmp_recognition.recognition.error_models.EuclideanError` on the
        output of :meth:`predict` (bit-identical), without its intermediate arrays."""
        idx, lead = self._mature(t)
        out = None
        if idx.size:
            L, m, n, S, D = idx.size, self.m, self.n, self.tempos.size, self.dim
            X = self._yc[:, :D]  # (m, D, H, n, S), object-centred
            X = X if L == self.horizon else X[:, :, idx]
            d = np.empty((L, m, n, S, D))
            np.add(X.transpose(2, 0, 3, 4, 1), self._goals_b, out=d)  # world frame, as predict
            d -= x
            d = d.reshape(L, m * n, S, D)
            out = (np.sqrt(np.einsum("lhsd,lhsd->lhs", d, d)), lead)
        if v is not None:
            self._spawn(np.asarray(x, float), np.asarray(v, float))
        return out


class FusedStepper:
    """In-place integration steps of equation (1) for a fixed batch, with preallocated buffers.

    Computes exactly what :func:`~dmp_recognition.recognition.tempo.rk4_step` (or ``midpoint_step``) with
    ``forcing`` = a :class:`~dmp_recognition.dmp.network.StackedForcing` computes (the same floating-point
    operations in the same order: bit-identical results), on the joint state ``y = [x, u]`` with
    preallocated buffers and no temporaries: the per-frame cost of the re-anchored modes. The work is done on
    component-major states (m, 2D, N) (:meth:`step_components`), where every arithmetic operation runs over
    contiguous rows of N states and the network is evaluated by
    :meth:`~dmp_recognition.dmp.network.StackedForcing.forward_components`; :meth:`step` takes the
    state-major (m, N, 2D) layout of ``rk4_step``.

    Parameters
    ----------
    forcing : StackedForcing
    m, N, dim : int
        Behaviours, states per behaviour, spatial dimension.
    h : array broadcastable to (m, N, 1)
        Nominal step per state, s.
    K, D : float
        Spring and damping of equation (1).
    integrator : {"rk4", "midpoint"}
    """

    def __init__(self, forcing, m: int, N: int, dim: int, h, K: float, D: float, integrator: str = "rk4") -> None:
        self.K, self.D = float(K), float(D)
        self._K64 = np.float64(K)  # a float64 scalar: K f is computed in float64 from the float32 network output
        self.dim = dim
        self.integrator = integrator
        self.forcing = forcing
        h = np.asarray(h, dtype=float)
        per_behaviour = h.ndim == 3 and h.shape[0] > 1
        self.h = np.broadcast_to(h, (m if per_behaviour else 1, N, 1)).transpose(0, 2, 1).copy()  # (m or 1, 1, N)
        self.h_half = 0.5 * self.h
        self.h_sixth = self.h / 6.0
        self.bufs = forcing.buffers(N)
        self.z, self.f32 = self.bufs.input, self.bufs.output  # network input and output, float32
        self.f = np.empty((m, dim, N))
        self.tmp = np.empty((m, dim, N))
        self.tmp2 = np.empty((m, 2 * dim, N))
        stages = 2 if integrator == "midpoint" else 4
        self.k = [np.empty((m, 2 * dim, N)) for _ in range(stages)]  # stage derivatives [u; a]
        self.y = [np.empty((m, 2 * dim, N)) for _ in range(stages - 1)]  # stage states
        self.yc: np.ndarray | None = None  # component-major copy for :meth:`step`

    def _deriv(self, y: np.ndarray, out: np.ndarray) -> None:
        """out = [v; K (0 - x) - D v + K f([x, v])] for y = [x; v] (m, 2D, N) (dmp_acceleration's operations)."""
        d = self.dim
        self.z[...] = y  # float64 -> float32, as StackedForcing's conversion
        self.forcing.forward_components(self.bufs)
        x, v = y[:, :d], y[:, d:]
        out[:, :d] = v
        a = out[:, d:]
        np.multiply(x, -self.K, out=a)  # == K * (0 - x) bit for bit (negation is exact)
        np.multiply(self.D, v, out=self.tmp)
        a -= self.tmp
        np.multiply(self.f32, self._K64, out=self.f)  # exact float32 -> float64, then K f in float64
        a += self.f

    def _axpy(self, base: np.ndarray, hh: np.ndarray, k: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out = base + hh * k."""
        np.multiply(hh, k, out=out)
        out += base
        return out

    def step(self, y: np.ndarray) -> None:
        """Advance the joint states ``y = [x, u]`` (m, N, 2D; object-centred m, nominal m/s) one step, in place."""
        if self.yc is None:
            self.yc = np.empty(self.tmp2.shape)
        yc = self.yc
        yc[...] = np.swapaxes(y, 1, 2)
        self.step_components(yc)
        y[...] = np.swapaxes(yc, 1, 2)

    def step_components(self, y: np.ndarray) -> None:
        """Advance component-major joint states ``y = [x; u]`` (m, 2D, N; object-centred m, nominal m/s) one
        step, in place."""
        k1, k2 = self.k[:2]
        y2 = self.y[0]
        self._deriv(y, k1)
        if self.integrator == "midpoint":
            self._deriv(self._axpy(y, self.h_half, k1, y2), k2)
            np.multiply(self.h, k2, out=self.tmp2)
            y += self.tmp2
            return
        k3, k4 = self.k[2:]
        y3, y4 = self.y[1:]
        self._deriv(self._axpy(y, self.h_half, k1, y2), k2)
        self._deriv(self._axpy(y, self.h_half, k2, y3), k3)
        self._deriv(self._axpy(y, self.h, k3, y4), k4)
        # y + (h / 6) * (k1 + 2 k2 + 2 k3 + k4)
        acc, t = self.y[0], self.tmp2
        np.multiply(2, k2, out=t)
        np.add(k1, t, out=acc)
        np.multiply(2, k3, out=t)
        acc += t
        acc += k4
        acc *= self.h_sixth
        y += acc
