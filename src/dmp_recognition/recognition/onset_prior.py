"""Onset prior: where each behaviour starts relative to its object, as a prior over the hypotheses.

The paper scores a hypothesis only by how well its simulation follows the motion (eq. 6). A generative model of a
behaviour also says where its motions start: ``p(trajectory | b, o) = p(x0 - g_o | b) prod_k p(x_k | x_<k, b, o)``.
The re-anchored modes score the second factor; this module supplies the first, so that a hypothesis starts with
the score::

    prior cost_{b,o} = 0.5 sum_d ((x0 - g_o - mu_b)_d / sigma_d)^2          (nats, constant dropped)

``mu_b`` is the mean onset position of behaviour b relative to its object (metres, object-centred as the DMPs),
``sigma`` the per-axis standard deviation of onsets around their behaviour's mean, pooled over behaviours. A mode
adds ``onset_prior_weight * cost`` to every hypothesis' score at onset (a constant per hypothesis, so it shifts the
score gaps of the Upsilon rule from the first frame on). On LASA, where every shape starts in its own region, this
is decisive; on the reaching set, where every reach starts at the same rest position, it carries almost no
information, and the comparison keeps it only where the validation HM gains (docs/comparison/report.md).

Onsets are found as :func:`~dmp_recognition.recognition.recognizer.recognize_trial` finds them (the paper's speed
trimming, the first observed frame). The model is stored as JSON (:meth:`OnsetPrior.save`), checked on load.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.model_files import read_json, write_json
from dmp_recognition.recognition.recognizer import episode_bounds

ONSET_PRIOR_FORMAT = "dmp_recognition.onset_prior"
ONSET_PRIOR_VERSION = 1
DEFAULT_SIGMA_FLOOR = 0.005  # m: no onset spread tighter than half a centimetre


class OnsetPriorError(ValueError):
    """An onset prior is missing, malformed, or does not match the library it is used with."""


def trial_onset(trial, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> tuple[np.ndarray, int]:
    """Observed hand position (m) and frame index of a trial's motion onset, as ``recognize_trial`` finds it."""
    onset, _ = episode_bounds(trial, speed_threshold)
    return np.asarray(trial.hand[onset], dtype=float), onset


def object_centred_positions(trials: Sequence, behaviours: Sequence[str], where, error=ValueError) -> dict:
    """Per behaviour, the positions ``where(trial) -> (x (m), frame)`` of its trials relative to their labelled
    object at ``frame``: dict behaviour -> array (N, D). Raises ``error`` when a behaviour has no trial or a
    trial's object has no position."""
    rel: dict = {b: [] for b in behaviours}
    for tr in trials:
        if tr.behaviour not in rel:
            continue
        if tr.object not in tr.objects:
            raise error(f"trial {tr.trial_id}: its object {tr.object!r} has no position")
        x, k = where(tr)
        rel[tr.behaviour].append(x - tr.object_position(tr.object, k))
    empty = [b for b in behaviours if not rel[b]]
    if empty:
        raise error(f"no training trial of behaviour(s) {empty}")
    return {b: np.asarray(v) for b, v in rel.items()}


def check_library_behaviours(behaviours: Sequence[str], dim: int, library, what: str, error=ValueError) -> None:
    """Raise ``error`` unless ``behaviours`` cover the library's and ``dim`` is its dimension."""
    missing = [b for b in library.behaviours_ if b not in behaviours]
    if missing:
        raise error(f"the {what} has no behaviour(s) {missing} of the library (it has {list(behaviours)})")
    if library.dim_ != dim:
        raise error(f"the {what} is {dim}-D, the library {library.dim_}-D")


@dataclass
class OnsetPrior:
    """Gaussian onset position per behaviour, object-centred, with a pooled per-axis spread.

    Attributes
    ----------
    behaviours : list of str
    mean : array, shape (B, D)
        Mean onset position of each behaviour relative to its object, m.
    sigma : array, shape (D,)
        Pooled per-axis standard deviation of onsets around their behaviour's mean, m.
    counts : list of int
        Onsets each mean is based on.
    """

    behaviours: list
    mean: np.ndarray
    sigma: np.ndarray
    counts: list = field(default_factory=list)
    report: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """Spatial dimension D."""
        return int(self.mean.shape[1])

    @classmethod
    def fit(
        cls,
        trials: Sequence,
        behaviours: Sequence[str] | None = None,
        speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD,
        sigma_floor: float = DEFAULT_SIGMA_FLOOR,
    ) -> OnsetPrior:
        """Fit on labelled trials (behaviour and object set); ``behaviours`` fixes the order (default: sorted).

        Raises :class:`OnsetPriorError` when a behaviour has no trial or a trial lacks its object.
        """
        names = list(behaviours) if behaviours is not None else sorted({t.behaviour for t in trials})
        rel = object_centred_positions(trials, names, lambda tr: trial_onset(tr, speed_threshold), OnsetPriorError)
        mean = np.array([np.mean(rel[b], axis=0) for b in names])
        resid = np.concatenate([np.asarray(rel[b]) - mean[i] for i, b in enumerate(names)])
        sigma = np.maximum(np.sqrt(np.mean(resid**2, axis=0)), float(sigma_floor))
        return cls(
            behaviours=names,
            mean=mean,
            sigma=sigma,
            counts=[len(rel[b]) for b in names],
            report={
                "fitted_on": f"{len(resid)} trials",
                "speed_threshold_m_s": float(speed_threshold),
                "sigma_floor_m": float(sigma_floor),
            },
        )

    def check_library(self, library) -> None:
        """Raise :class:`OnsetPriorError` unless the prior covers the library's behaviours in its dimension."""
        check_library_behaviours(self.behaviours, self.dim, library, "onset prior", OnsetPriorError)

    def cost(self, x0: np.ndarray, goals: np.ndarray, behaviours: Sequence[str], objects: Sequence[int]) -> np.ndarray:
        """Prior cost (nats) of each hypothesis for the onset position ``x0`` (m).

        ``goals`` (n, D) are the object positions (m); hypothesis h is behaviour ``behaviours[h]`` on object
        ``objects[h]`` (an index into ``goals``). Returns shape (H,).
        """
        idx = [self.behaviours.index(b) for b in behaviours]
        rel = np.asarray(x0, float)[None, :] - np.asarray(goals, float)[np.asarray(objects, int)]
        z = (rel - self.mean[idx]) / self.sigma
        return 0.5 * np.einsum("hd,hd->h", z, z)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """JSON-serialisable form."""
        return {
            "format": ONSET_PRIOR_FORMAT,
            "version": ONSET_PRIOR_VERSION,
            "behaviours": list(self.behaviours),
            "mean_m": self.mean.tolist(),
            "sigma_m": self.sigma.tolist(),
            "counts": list(self.counts),
            "report": self.report,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the prior as JSON to ``path``; returns the path."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> OnsetPrior:
        """Read a prior written by :meth:`save`; raises :class:`OnsetPriorError` naming the problem."""
        d = read_json(path, ONSET_PRIOR_FORMAT, ONSET_PRIOR_VERSION, OnsetPriorError, "onset prior")
        try:
            behaviours = [str(b) for b in d["behaviours"]]
            mean = np.asarray(d["mean_m"], dtype=float)
            sigma = np.asarray(d["sigma_m"], dtype=float)
            counts = [int(c) for c in d.get("counts", [])]
        except (KeyError, TypeError, ValueError) as exc:
            raise OnsetPriorError(f"{path}: missing or invalid field ({exc})") from None
        if mean.ndim != 2 or mean.shape[0] != len(behaviours) or not np.all(np.isfinite(mean)):
            raise OnsetPriorError(f"{path}: mean_m must be a finite (behaviours, dim) array")
        if sigma.shape != (mean.shape[1],) or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
            raise OnsetPriorError(f"{path}: sigma_m must be {mean.shape[1]} positive numbers")
        return cls(behaviours=behaviours, mean=mean, sigma=sigma, counts=counts, report=dict(d.get("report", {})))


def as_onset_prior(value) -> OnsetPrior | None:
    """An :class:`OnsetPrior` from an instance, the path of its JSON file, or None (no prior)."""
    if value is None or isinstance(value, OnsetPrior):
        return value
    if isinstance(value, (str, os.PathLike)):
        return OnsetPrior.load(value)
    raise OnsetPriorError(f"onset_prior must be an OnsetPrior or the path of its JSON file, got {type(value).__name__}")


__all__ = [
    "OnsetPrior",
    "OnsetPriorError",
    "as_onset_prior",
    "trial_onset",
    "object_centred_positions",
    "check_library_behaviours",
    "ONSET_PRIOR_FORMAT",
]
