"""Calibrated likelihood: a residual noise model per behaviour, by lead (horizon) and progress.

A prediction of behaviour b made ``l`` frames ahead misses the observation by a residual r (metres). The
noise model says ``r ~ N(0, sigma^2_{b,l,p} I)`` per axis, with p the progress bin of the motion towards the
hypothesis' object (``1 - |x - g| / |x0 - g|``, computable online). The error of a hypothesis becomes the
negative log-likelihood of its residuals::

    nll = temperature * (0.5 |r|^2 / sigma^2 + D ln sigma)          (constant 0.5 D ln 2 pi dropped)

Residuals of overlapping predictions are correlated, so the summed NLL over-counts evidence; a single
``temperature`` fitted on held-out trials (the cross-entropy of the true hypothesis' posterior, i.e.
temperature scaling) makes ``softmax(-score)`` a calibrated posterior. The Upsilon rule then compares a
posterior odds ratio, which means the same on any data set and in any unit.

The model is fitted on held-out training demonstrations (:func:`collect_residuals`, then
:meth:`ResidualNoiseModel.fit` and :func:`fit_temperature`), stored as JSON (:meth:`ResidualNoiseModel.save`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.error_models import ErrorModel
from dmp_recognition.recognition.model_files import read_json, write_json
from dmp_recognition.recognition.rollout_policies import RolloutPolicy

CALIBRATION_FORMAT = "dmp_recognition.residual_noise_model"
CALIBRATION_VERSION = 1
DEFAULT_SIGMA_FLOOR = 0.0005  # m: no residual model tighter than half a millimetre (marker noise scale)
DEFAULT_PRIOR_COUNT = 20.0  # residuals: shrinkage of a progress bin towards its lead's variance


class CalibrationError(ValueError):
    """A noise model is missing, malformed, or does not match the library / rollout it is used with."""


def progress_bin(progress: npt.ArrayLike, bins: int) -> np.ndarray:
    """Index of the progress bin (``bins`` equal bins of [0, 1]) of progress values (clipped to [0, 1])."""
    p = np.clip(np.nan_to_num(np.asarray(progress, dtype=float), nan=0.0), 0.0, 1.0 - 1e-9)
    return (p * bins).astype(int)


@dataclass
class ResidualNoiseModel:
    """Per-behaviour, per-lead, per-progress-bin residual variance (per axis, m^2).

    Attributes
    ----------
    behaviours : list of str
    var : array, shape (B, L, P)
        Variance per axis of the residual of behaviour b at lead l + 1 in progress bin p, m^2.
    counts : array, shape (B, L, P)
        Residuals the estimate is based on.
    dim : int
        Spatial dimension D.
    temperature : float
        Scale of the summed NLL (temperature scaling, see the module docstring).
    policy : dict
        Description of the rollout the residuals came from (name, horizon, leads, tempos).
    """

    behaviours: list
    var: np.ndarray
    counts: np.ndarray
    dim: int
    temperature: float = 1.0
    policy: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    @property
    def max_lead(self) -> int:
        """Largest lead (frames) with its own estimate; longer leads use it."""
        return int(self.var.shape[1])

    @property
    def progress_bins(self) -> int:
        """Number of progress bins P."""
        return int(self.var.shape[2])

    def sigma(self, behaviour: str, lead: int, progress: float = 0.0) -> float:
        """Residual standard deviation per axis (m) of ``behaviour`` at ``lead`` frames and ``progress``."""
        b = self.behaviour_index(behaviour)
        lead_i = min(max(int(lead), 1), self.max_lead) - 1
        return float(math.sqrt(self.var[b, lead_i, int(progress_bin(progress, self.progress_bins))]))

    def behaviour_index(self, behaviour: str) -> int:
        """Index of ``behaviour``; raises :class:`CalibrationError` if the model has none for it."""
        try:
            return self.behaviours.index(behaviour)
        except ValueError:
            raise CalibrationError(
                f"the noise model has no residuals of behaviour {behaviour!r} (it knows {self.behaviours})"
            ) from None

    @classmethod
    def fit(
        cls,
        residuals: dict,
        dim: int,
        progress_bins: int = 1,
        max_lead: int | None = None,
        sigma_floor: float = DEFAULT_SIGMA_FLOOR,
        prior_count: float = DEFAULT_PRIOR_COUNT,
        policy: dict | None = None,
    ) -> ResidualNoiseModel:
        """Maximum-likelihood isotropic variances from residuals.

        Parameters
        ----------
        residuals : dict
            ``{behaviour: (lead (N,) int frames, progress (N,), squared residual norm (N,) m^2)}``.
        dim : int
            Spatial dimension D (the per-axis variance is ``mean(|r|^2) / D``).
        progress_bins : int, optional (default: 1)
            Progress bins P; each bin's variance is shrunk towards its lead's with ``prior_count``.
        max_lead : int, optional
            Largest lead estimated separately (default: the largest lead seen).
        sigma_floor : float, optional (default: 0.0005)
            Smallest standard deviation, m.
        """
        if not residuals:
            raise CalibrationError("no residuals to fit a noise model")
        if progress_bins < 1:
            raise CalibrationError(f"progress_bins must be >= 1, got {progress_bins}")
        behaviours = list(residuals)
        arrays = {b: tuple(np.asarray(a) for a in residuals[b]) for b in behaviours}
        for b, (lead, prog, r2) in arrays.items():
            if not (lead.shape == prog.shape == r2.shape) or lead.size == 0:
                raise CalibrationError(f"residuals of {b!r}: need equal, non-empty lead/progress/r2 arrays")
        L = int(max_lead or max(int(a[0].max()) for a in arrays.values()))
        var = np.zeros((len(behaviours), L, progress_bins))
        counts = np.zeros_like(var)
        floor = sigma_floor**2
        for bi, b in enumerate(behaviours):
            lead, prog, r2 = arrays[b]
            li = np.clip(lead.astype(int), 1, L) - 1
            pb = progress_bin(prog, progress_bins)
            total_mean = max(float(r2.mean()) / dim, floor)
            lead_var = np.empty(L)
            for k in range(L):
                sel = li == k
                n = int(sel.sum())
                # a lead without residuals borrows the previous lead's variance (or the overall one)
                prev = lead_var[k - 1] if k else total_mean
                lead_var[k] = max(float(r2[sel].sum()) / dim / n, floor) if n else prev
                for p in range(progress_bins):
                    s2 = sel & (pb == p)
                    c = float(s2.sum())
                    counts[bi, k, p] = c
                    raw = float(r2[s2].sum()) / dim
                    var[bi, k, p] = (
                        max((raw + prior_count * lead_var[k]) / (c + prior_count), floor)
                        if progress_bins > 1
                        else lead_var[k]
                    )
        return cls(behaviours=behaviours, var=var, counts=counts, dim=int(dim), policy=dict(policy or {}))

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """JSON-serialisable form."""
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "behaviours": list(self.behaviours),
            "dim": self.dim,
            "temperature": self.temperature,
            "policy": self.policy,
            "sigma_m": np.sqrt(self.var).tolist(),
            "counts": self.counts.astype(int).tolist(),
            "report": self.report,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the model as JSON to ``path`` (a file); returns the path."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> ResidualNoiseModel:
        """Read a model written by :meth:`save`; raises :class:`CalibrationError` naming the problem."""
        d = read_json(path, CALIBRATION_FORMAT, CALIBRATION_VERSION, CalibrationError, "calibration")
        try:
            sig = np.asarray(d["sigma_m"], dtype=float)
            counts = np.asarray(d["counts"], dtype=float)
            behaviours = [str(b) for b in d["behaviours"]]
            dim, temperature = int(d["dim"]), float(d["temperature"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{path}: missing or invalid field ({exc})") from None
        if sig.ndim != 3 or sig.shape[0] != len(behaviours) or not np.all(np.isfinite(sig)) or np.any(sig <= 0):
            raise CalibrationError(f"{path}: sigma_m must be a positive (behaviours, leads, bins) array")
        if not (temperature > 0 and math.isfinite(temperature)):
            raise CalibrationError(f"{path}: temperature must be a positive number")
        return cls(
            behaviours=behaviours,
            var=sig**2,
            counts=counts,
            dim=dim,
            temperature=temperature,
            policy=dict(d.get("policy", {})),
            report=dict(d.get("report", {})),
        )


class CalibratedError(ErrorModel):
    """Negative log-likelihood of the residuals under a :class:`ResidualNoiseModel` (see the module docstring).

    Parameters
    ----------
    noise : ResidualNoiseModel
    temperature : float, optional
        Overrides ``noise.temperature``.
    score : {"nll", "euclidean"}, optional (default: "nll")
        Increment of the score: the NLL above, or the paper's Euclidean distance (metres; the noise model
        then only provides the fit statistic ``last_z2`` of the reject option, the temperature is unused).
    """

    name = "calibrated"
    SCORES = ("nll", "euclidean")

    def __init__(self, noise: ResidualNoiseModel, temperature: float | None = None, score: str = "nll") -> None:
        if not isinstance(noise, ResidualNoiseModel):
            raise CalibrationError(f"noise must be a ResidualNoiseModel, got {type(noise).__name__}")
        if score not in self.SCORES:
            raise CalibrationError(f"score must be one of {self.SCORES}, got {score!r}")
        self.score = score
        self.noise = noise
        self.temperature = float(noise.temperature if temperature is None else temperature)
        self._log_var = np.log(noise.var)
        self.last_z2: np.ndarray | None = None

    def bind(self, labels) -> None:
        super().bind(labels)
        self._b = np.array([self.noise.behaviour_index(b) for b, _ in self.labels])
        self._d0 = None
        # per (lead, hypothesis) tables of the progress-free model: the per-frame path only indexes them
        self._lv1 = self._log_var[self._b, :, 0].T.copy()  # (max_lead, H)
        self._inv1 = np.exp(-self._lv1)

    def bind_episode(self, x0: np.ndarray, goals: np.ndarray, object_index: np.ndarray) -> None:
        """Episode geometry for the progress bins: onset position (m), object centres (n, D), object of each
        hypothesis (H,)."""
        self._goals = np.asarray(goals, dtype=float)[np.asarray(object_index)]
        self._d0 = np.maximum(np.linalg.norm(np.asarray(x0, float)[None] - self._goals, axis=1), 1e-6)

    def progress(self, observed: np.ndarray) -> np.ndarray:
        """Progress of each hypothesis towards its object, ``1 - |x - g| / |x0 - g|`` (0 before bind_episode)."""
        if self._d0 is None:
            return np.zeros(len(self.labels))
        return 1.0 - np.linalg.norm(observed[None] - self._goals, axis=1) / self._d0

    def cost_grid(self, predicted: np.ndarray, observed: np.ndarray, lead: np.ndarray) -> np.ndarray:
        """NLL increments, shape (L, H, S), of predictions (L, H, S, D) maturing at ``observed`` (D,).

        Also sets ``last_z2`` (L, H, S): squared residual per axis in units of the model variance
        (chi^2 per degree of freedom; 1 on average when the model is right).
        """
        lead = np.asarray(lead, dtype=int)
        lead_i = (
            lead - 1
            if 1 <= lead.min() and lead.max() <= self.noise.max_lead
            else np.clip(lead, 1, self.noise.max_lead) - 1
        )
        if self.noise.progress_bins > 1:
            pb = progress_bin(self.progress(observed), self.noise.progress_bins)
            lv = self._log_var[self._b[None, :], lead_i[:, None], pb[None, :]]  # (L, H)
            inv = np.exp(-lv)[..., None]
        else:
            lv = self._lv1[lead_i]
            inv = self._inv1[lead_i][..., None]
        d = predicted - observed
        r2 = np.einsum("lhsd,lhsd->lhs", d, d)
        dim = observed.shape[-1]
        self.last_z2 = r2 * inv / dim
        if self.score == "euclidean":
            return np.sqrt(r2)
        return self.temperature * (0.5 * r2 * inv + 0.5 * dim * lv[..., None])

    def cost(self, predicted, observed, lead_frames=0) -> np.ndarray:
        """Flat interface of :class:`ErrorModel`: predictions (H, D) all made ``lead_frames`` ahead."""
        lead = np.atleast_1d(np.asarray(lead_frames, dtype=int))[:1]
        return self.cost_grid(np.asarray(predicted)[None, :, None, :], np.asarray(observed), lead)[0, :, 0]


def normalise_prediction(out) -> tuple[np.ndarray, np.ndarray] | None:
    """Rollout-policy output as (predicted (L, H, S, D), lead (L,)): accepts the paper's ((H, D), int)."""
    if out is None:
        return None
    pred, lead = out
    pred = np.asarray(pred, dtype=float)
    if pred.ndim == 2:
        pred = pred[None, :, None, :]
        lead = np.atleast_1d(np.asarray(lead, dtype=int))
    return pred, np.asarray(lead, dtype=int)


def collect_residuals(
    library,
    episodes: Sequence[dict],
    policy_factory: Callable[[], RolloutPolicy],
    velocity_window: int = pp.VELOCITY_WINDOW_FRAMES,
) -> dict:
    """Residuals of the true hypothesis' predictions on labelled episodes.

    Parameters
    ----------
    library : BehaviourLibrary
    episodes : sequence of dict
        Each with ``t`` (F,) s, ``x`` (F, D) m (NaN = unobserved), ``x0``/``v0`` (D,) onset state (m, m/s),
        ``goals`` (n, D) m, ``behaviour`` (str) and ``object_index`` (int, row of ``goals``); see
        :func:`episode_from_trial`.
    policy_factory : callable
        Returns a fresh rollout policy (e.g. ``lambda: ReanchoredRollout(horizon=10)``).
    velocity_window : int, optional (default: 5)
        Frames of the causal velocity fit (the recognizer's, :attr:`OnlineRecognizer.velocity_window`).

    Returns
    -------
    dict
        ``{behaviour: (lead (N,), progress (N,), |r|^2 (N,) m^2)}``; with a tempo grid, the tempo closest to 1.
    """
    out: dict = {}
    n_obj = None
    for ep in episodes:
        goals = np.asarray(ep["goals"], dtype=float)
        n_obj = goals.shape[0]
        h = library.behaviour_index(ep["behaviour"]) * n_obj + int(ep["object_index"])
        policy = policy_factory()
        policy.start(library, float(ep["t"][0]), np.asarray(ep["x0"], float), np.asarray(ep["v0"], float), goals)
        tempos = getattr(policy, "tempos", np.ones(1))
        s_idx = int(np.argmin(np.abs(np.log(tempos))))
        g = goals[int(ep["object_index"])]
        d0 = max(float(np.linalg.norm(np.asarray(ep["x0"], float) - g)), 1e-6)
        est = pp.CausalVelocityEstimator(window=velocity_window)
        est.push(ep["t"][0], ep["x0"])
        leads, progs, r2s = out.setdefault(ep["behaviour"], ([], [], []))
        for k in range(1, len(ep["t"])):
            x = np.asarray(ep["x"][k], dtype=float)
            if not np.all(np.isfinite(x)):
                continue
            est.push(ep["t"][k], x)
            res = normalise_prediction(policy.predict(ep["t"][k], x, est.velocity()))
            if res is None:
                continue
            pred, lead = res
            r = pred[:, h, s_idx] - x[None]
            leads.append(lead)
            progs.append(np.full(lead.shape, 1.0 - np.linalg.norm(x - g) / d0))
            r2s.append(np.einsum("ld,ld->l", r, r))
    return {b: tuple(np.concatenate(a) if a else np.zeros(0) for a in v) for b, v in out.items()}


def episode_from_trial(
    trial,
    speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD,
    onset_delay: int = 0,
    velocity_window: int = pp.VELOCITY_WINDOW_FRAMES,
) -> dict:
    """The episode :func:`~dmp_recognition.recognition.recognizer.recognize_trial` would run on ``trial``
    (same trimming (m/s) and onset state), as the dict :func:`collect_residuals` takes."""
    from dmp_recognition.recognition.recognizer import onset_state

    t, x = trial.t, trial.hand
    onset, stop = pp.trim_by_speed(t, x, threshold=speed_threshold)
    onset = min(onset + int(onset_delay), stop - 1)
    while onset < stop - 1 and not np.all(np.isfinite(x[onset])):
        onset += 1
    x0, v0 = onset_state(t, x, onset, window=velocity_window)
    names = list(trial.objects)
    goals = np.array([trial.object_position(n, onset) for n in names])
    return {
        "t": t[onset:stop],
        "x": x[onset:stop],
        "x0": x0,
        "v0": v0,
        "goals": goals,
        "behaviour": trial.behaviour,
        "object_index": names.index(trial.object),
    }


def fit_temperature(histories: Sequence[np.ndarray], true_index: Sequence[int], bounds=(1e-4, 10.0)) -> float:
    """Temperature minimising the cross-entropy of the true hypothesis under ``softmax(-T * score)``.

    Parameters
    ----------
    histories : sequence of arrays, shape (F_i, H)
        Score histories (summed NLL at temperature 1) of held-out trials.
    true_index : sequence of int
        Column of the true hypothesis in each history.

    Returns
    -------
    float
        T; every frame of a trial has weight 1 / F_i (each trial counts once).
    """
    from scipy.optimize import minimize_scalar
    from scipy.special import logsumexp

    if not histories:
        raise CalibrationError("no score histories to fit a temperature")
    E = np.vstack([np.asarray(h, float) - np.asarray(h, float).min(axis=1, keepdims=True) for h in histories])
    idx = np.concatenate([np.full(len(h), int(k)) for h, k in zip(histories, true_index)])
    w = np.concatenate([np.full(len(h), 1.0 / len(h)) for h in histories])

    def loss(log_t: float) -> float:
        T = math.exp(log_t)
        lp = -T * E[np.arange(len(idx)), idx] - logsumexp(-T * E, axis=1)
        return float(-(w * lp).sum())

    res = minimize_scalar(loss, bounds=(math.log(bounds[0]), math.log(bounds[1])), method="bounded")
    return float(math.exp(res.x))
