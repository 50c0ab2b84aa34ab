"""Prefix classifiers: per-frame class scores of an onset-aligned, growing prefix of the observed motion.

Every baseline sees exactly what the recognizer sees: the trial trimmed with the paper's speed threshold
(:func:`~dmp_recognition.preprocessing.trim_by_speed`), starting at the same onset frame (plus the same
``onset_delay``), frames up to the current one only. Occluded frames are held at the last observed position
(causal). Each produces a :class:`~dmp_recognition.evaluation.metrics.TrialRecord` whose ``errors`` are class
scores (lower is better), so the same Upsilon-style rule (score gap > ln threshold), sweep, forced accuracy
and A / E / HM apply unchanged.

- :class:`DTWNearestNeighbour`: score of class c = smallest dependent DTW distance (dtaidistance, Sakoe-Chiba
  window) between the prefix and the equally long prefix of a training motion of class c (m).
- :class:`EuclideanKNN`: score = mean of the ``k`` smallest Euclidean distances between the prefix and
  class c's training prefixes of the same length (m).
- :class:`GaussianPrefix`: per class and frame since onset a Gaussian (per-axis mean and variance) of the
  training positions; score = summed negative log-likelihood of the prefix (the template-likelihood reach
  prediction of Perez-D'Arpino & Shah 2015).

Training motions shorter than a prefix are held at their last position (the hand rests at the end).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.evaluation.metrics import TrialRecord


class BaselineError(ValueError):
    """A baseline is used before fitting, or given unlabelled / malformed trials."""


def motion_of_trial(
    trial, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD, onset_delay: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trimmed motion the recognizer sees: times (F,) s, causally filled positions (F, D) m, observed (F,).

    Same onset rule as :func:`~dmp_recognition.recognition.recognizer.recognize_trial`.
    """
    t, x = trial.t, trial.hand
    onset, stop = pp.trim_by_speed(t, x, threshold=speed_threshold)
    onset = min(onset + int(onset_delay), stop - 1)
    while onset < stop - 1 and not np.all(np.isfinite(x[onset])):
        onset += 1
    xs = np.array(x[onset:stop], dtype=float)
    observed = np.all(np.isfinite(xs), axis=1)
    for k in range(1, len(xs)):
        if not observed[k]:
            xs[k] = xs[k - 1]
    return t[onset:stop] - t[onset], xs, observed


def _pad(x: np.ndarray, length: int) -> np.ndarray:
    if len(x) >= length:
        return x[:length]
    return np.vstack([x, np.repeat(x[-1:], length - len(x), axis=0)])


class PrefixBaseline:
    """Base class: fit on labelled training trials, score test trials frame by frame.

    Parameters
    ----------
    speed_threshold : float, optional (default: 0.05)
        Trimming threshold, m/s.
    """

    name = "base"

    def __init__(self, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> None:
        self.speed_threshold = float(speed_threshold)
        self.labels_: list = []

    def fit(self, trials: Sequence) -> PrefixBaseline:
        """Store the training motions of labelled trials; returns self."""
        trials = list(trials)
        if not trials:
            raise BaselineError("no training trials")
        self.labels_, self.train_ = [], []
        labels: list[int] = []
        for tr in trials:
            if tr.behaviour is None or tr.object is None:
                raise BaselineError(f"training trial {tr.trial_id} has no label")
            lab = (tr.behaviour, tr.object)
            if lab not in self.labels_:
                self.labels_.append(lab)
            _, x, _ = motion_of_trial(tr, self.speed_threshold)
            self.train_.append(x)
            labels.append(self.labels_.index(lab))
        self.train_label_ = np.asarray(labels)
        self._fit()
        return self

    def _fit(self) -> None:
        pass

    def scores(self, x: np.ndarray, observed: np.ndarray) -> np.ndarray:
        """Class scores after every prefix, shape (F, C) (lower = more likely)."""
        raise NotImplementedError

    def record(self, trial, onset_delay: int = 0) -> TrialRecord:
        """The :class:`TrialRecord` of one test trial."""
        if not self.labels_:
            raise BaselineError(f"{type(self).__name__} is not fitted")
        t, x, observed = motion_of_trial(trial, self.speed_threshold, onset_delay)
        return TrialRecord(
            trial_id=trial.trial_id,
            true_label=tuple(trial.label),
            labels=list(self.labels_),
            t=t,
            errors=self.scores(x, observed),
            observed=observed,
            motion_frames=len(t),
        )

    def records(self, trials: Sequence, onset_delay: int = 0) -> list[TrialRecord]:
        """:meth:`record` of every trial."""
        return [self.record(tr, onset_delay) for tr in trials]

    def _class_reduce(self, dist: np.ndarray, k: int = 1) -> np.ndarray:
        """(F, N) distances to the training motions -> (F, C): mean of the k smallest per class."""
        out = np.empty((dist.shape[0], len(self.labels_)))
        for c in range(len(self.labels_)):
            d = np.sort(dist[:, self.train_label_ == c], axis=1)
            out[:, c] = d[:, :k].mean(axis=1)
        return out


class DTWNearestNeighbour(PrefixBaseline):
    """1-NN dependent DTW on onset-aligned prefixes (dtaidistance ``dtw_ndim``, C implementation).

    Parameters
    ----------
    window : int, optional (default: 10)
        Sakoe-Chiba band, frames (0.33 s at 30 Hz).
    """

    name = "1-NN DTW"

    def __init__(self, window: int = 10, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> None:
        super().__init__(speed_threshold)
        self.window = int(window)

    def scores(self, x, observed):
        from dtaidistance import dtw_ndim

        F = len(x)
        dist = np.empty((F, len(self.train_)))
        for i, tr in enumerate(self.train_):
            _, paths = dtw_ndim.warping_paths_fast(
                np.ascontiguousarray(x), np.ascontiguousarray(_pad(tr, F)), window=self.window
            )
            diag = np.arange(1, F + 1)
            dist[:, i] = paths[diag, diag]
        return self._class_reduce(dist, 1)


class EuclideanKNN(PrefixBaseline):
    """Class-wise k-NN on Euclidean prefixes: mean of the k smallest prefix distances per class.

    Parameters
    ----------
    k : int, optional (default: 3)
    """

    name = "k-NN Euclidean"

    def __init__(self, k: int = 3, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> None:
        super().__init__(speed_threshold)
        if k < 1:
            raise BaselineError(f"k must be >= 1, got {k}")
        self.k = int(k)

    def scores(self, x, observed):
        F = len(x)
        train = np.stack([_pad(tr, F) for tr in self.train_])  # (N, F, D)
        sq = ((train - x[None]) ** 2).sum(-1)  # (N, F)
        dist = np.sqrt(np.cumsum(sq, axis=1)).T  # (F, N)
        return self._class_reduce(dist, self.k)


class GaussianPrefix(PrefixBaseline):
    """Per-class, per-frame Gaussian template of the onset-aligned trajectory (Perez-D'Arpino & Shah 2015).

    Parameters
    ----------
    sigma_floor : float, optional (default: 0.002)
        Smallest per-axis standard deviation of a template frame, m.
    """

    name = "Gaussian prefix"

    def __init__(self, sigma_floor: float = 0.002, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> None:
        super().__init__(speed_threshold)
        self.sigma_floor = float(sigma_floor)

    def _fit(self) -> None:
        self.length_ = max(len(x) for x in self.train_)
        means, variances = [], []
        for c in range(len(self.labels_)):
            X = np.stack([_pad(x, self.length_) for x, lab in zip(self.train_, self.train_label_) if lab == c])
            means.append(X.mean(axis=0))
            variances.append(np.maximum(X.var(axis=0, ddof=1 if len(X) > 1 else 0), self.sigma_floor**2))
        self.mean_, self.var_ = np.stack(means), np.stack(variances)  # (C, T, D)

    def scores(self, x, observed):
        F = len(x)
        idx = np.minimum(np.arange(F), self.length_ - 1)
        mu, var = self.mean_[:, idx], self.var_[:, idx]  # (C, F, D)
        nll = 0.5 * (((x[None] - mu) ** 2) / var + np.log(var)).sum(-1)  # (C, F)
        nll = nll * np.asarray(observed, float)[None]  # occluded frames add nothing
        return np.cumsum(nll, axis=1).T
