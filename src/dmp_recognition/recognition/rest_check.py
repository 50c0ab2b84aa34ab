"""Rest check: at the end of a motion, "no known action" when the hand came to rest where no known behaviour ends.

Every behaviour ends at its own place relative to its object (reaching: beside, in front of, or on the other side
of it). The check stores each behaviour's demonstrated rest point ``r_b`` (the mean, over its training
demonstrations, of the last observed frame of the trimmed motion minus the object position) and, when an
episode ends, computes for every hypothesis (b, o)::

    rest misfit_{b,o} = |x_rest - (g_o + r_b)|                    (metres)

``x_rest`` is where the hand came to rest: online the mean hand position over the rest that ended the episode
(:class:`~dmp_recognition.recognition.episodes.MotionSegmenter`), offline the last observed frame of the trimmed
motion (within 1 cm of it on the reaching set, test/test_core_episodes.py).
The statistic is the smallest misfit over the hypotheses (the nearest known way to end); above ``threshold`` the
episode ends rejected, whether or not a decision was taken earlier (a decision is then retracted: the robot may
abort its reaction). The threshold is set on known held-out demonstrations (:meth:`RestCheck.calibrate`: their
largest statistic plus a margin), so known motions pass.

Why demonstrated rest points and not the DMP's own attractor: the networks are trained on the trimmed motion
(speed >= the trimming threshold, 0.05 m/s by default), so the forcing term near rest is extrapolated and the
learned DMPs come to rest 5-17 cm from where the demonstrations do (measured on the reaching set); known motions
would then look unknown. The check is blind to an unknown action that ends where a known one ends
(docs/comparison/report.md).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmp_recognition import preprocessing as pp
from dmp_recognition.recognition.model_files import read_json, write_json
from dmp_recognition.recognition.onset_prior import check_library_behaviours, object_centred_positions
from dmp_recognition.recognition.recognizer import episode_bounds

REST_CHECK_FORMAT = "dmp_recognition.rest_check"
REST_CHECK_VERSION = 1
DEFAULT_MARGIN = 0.01  # m added to the largest known held-out statistic


class RestCheckError(ValueError):
    """A rest check is missing, malformed, or does not match the library it is used with."""


def trial_rest(trial, speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD) -> tuple[np.ndarray, int]:
    """Last observed hand position (m) of a trial's trimmed motion and its frame index (what
    :func:`~dmp_recognition.recognition.recognizer.recognize_trial` ends the episode with)."""
    onset, stop = episode_bounds(trial, speed_threshold)
    for k in range(stop - 1, onset - 1, -1):
        if np.all(np.isfinite(trial.hand[k])):
            return np.asarray(trial.hand[k], dtype=float), int(onset)
    raise RestCheckError(f"trial {trial.trial_id}: no observed frame in the motion")


@dataclass
class RestCheck:
    """Demonstrated rest point per behaviour (object-centred) and the threshold of the rest misfit.

    Attributes
    ----------
    behaviours : list of str
    rest : array, shape (B, D)
        Mean rest position of each behaviour relative to its object, m.
    threshold : float
        Largest acceptable smallest rest misfit, m (inf until :meth:`calibrate`).
    speed_threshold : float
        Trimming threshold (m/s) the rest points were found with (the library's); trials are trimmed with it.
    """

    behaviours: list
    rest: np.ndarray
    threshold: float = math.inf
    counts: list = field(default_factory=list)
    report: dict = field(default_factory=dict)
    speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD

    @property
    def dim(self) -> int:
        """Spatial dimension D."""
        return int(self.rest.shape[1])

    @classmethod
    def fit(
        cls,
        trials: Sequence,
        behaviours: Sequence[str] | None = None,
        speed_threshold: float = pp.DEFAULT_SPEED_THRESHOLD,
    ) -> RestCheck:
        """Rest points from labelled demonstrations (threshold still inf: call :meth:`calibrate`)."""
        names = list(behaviours) if behaviours is not None else sorted({t.behaviour for t in trials})
        # the object position is taken at onset, as the recognizer holds the objects from the episode start
        rel = object_centred_positions(trials, names, lambda tr: trial_rest(tr, speed_threshold), RestCheckError)
        spread = np.concatenate([rel[b] - rel[b].mean(axis=0) for b in names])
        return cls(
            behaviours=names,
            rest=np.array([rel[b].mean(axis=0) for b in names]),
            counts=[len(rel[b]) for b in names],
            speed_threshold=float(speed_threshold),
            report={
                "fitted_on": f"{len(spread)} trials",
                "speed_threshold_m_s": float(speed_threshold),
                "rest_sd_m": np.sqrt(np.mean(spread**2, axis=0)).tolist(),
            },
        )

    def check_library(self, library) -> None:
        """Raise :class:`RestCheckError` unless the check covers the library's behaviours in its dimension."""
        check_library_behaviours(self.behaviours, self.dim, library, "rest check", RestCheckError)

    def misfit(
        self, x_rest: np.ndarray, goals: np.ndarray, behaviours: Sequence[str], objects: Sequence[int]
    ) -> np.ndarray:
        """Rest misfit (m) of each hypothesis: behaviour ``behaviours[h]`` on object ``goals[objects[h]]``."""
        idx = [self.behaviours.index(b) for b in behaviours]
        expected = np.asarray(goals, float)[np.asarray(objects, int)] + self.rest[idx]
        return np.linalg.norm(np.asarray(x_rest, float)[None, :] - expected, axis=1)

    def statistic(self, trial, behaviours: Sequence[str] | None = None) -> float:
        """Smallest rest misfit (m) of a recorded trial over ``behaviours`` (default all) x its objects."""
        x_rest, k = trial_rest(trial, self.speed_threshold)
        names = list(trial.objects)
        goals = np.array([trial.object_position(o, k) for o in names])
        bs = list(behaviours or self.behaviours)
        labels = [(b, j) for b in bs for j in range(len(names))]
        return float(self.misfit(x_rest, goals, [b for b, _ in labels], [j for _, j in labels]).min())

    def calibrate(
        self, known_trials: Sequence, margin: float = DEFAULT_MARGIN, behaviours: Sequence[str] | None = None
    ) -> float:
        """Set ``threshold`` = the largest statistic over ``known_trials`` (held-out demonstrations of known
        behaviours) + ``margin`` (m); returns it."""
        if not known_trials:
            raise RestCheckError("calibrate needs at least one known held-out trial")
        stats = [self.statistic(t, behaviours) for t in known_trials]
        self.threshold = float(max(stats) + margin)
        self.report.update(
            {
                "threshold_rule": f"max over {len(stats)} known held-out trials + {margin} m",
                "known_max_m": float(max(stats)),
            }
        )
        return self.threshold

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """JSON-serialisable form."""
        return {
            "format": REST_CHECK_FORMAT,
            "version": REST_CHECK_VERSION,
            "behaviours": list(self.behaviours),
            "rest_m": self.rest.tolist(),
            "threshold_m": self.threshold if math.isfinite(self.threshold) else None,
            "counts": list(self.counts),
            "report": self.report,
            "speed_threshold_m_s": self.speed_threshold,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the check as JSON to ``path``; returns the path."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> RestCheck:
        """Read a check written by :meth:`save`; raises :class:`RestCheckError` naming the problem."""
        d = read_json(path, REST_CHECK_FORMAT, REST_CHECK_VERSION, RestCheckError, "rest check")
        try:
            behaviours = [str(b) for b in d["behaviours"]]
            rest = np.asarray(d["rest_m"], dtype=float)
            threshold = math.inf if d.get("threshold_m") is None else float(d["threshold_m"])
            speed = float(
                d.get("speed_threshold_m_s", d.get("report", {}).get("speed_threshold_m_s", pp.DEFAULT_SPEED_THRESHOLD))
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise RestCheckError(f"{path}: missing or invalid field ({exc})") from None
        if rest.ndim != 2 or rest.shape[0] != len(behaviours) or not np.all(np.isfinite(rest)):
            raise RestCheckError(f"{path}: rest_m must be a finite (behaviours, dim) array")
        if not threshold > 0:
            raise RestCheckError(f"{path}: threshold_m must be a positive distance in metres")
        if not (math.isfinite(speed) and speed > 0):
            raise RestCheckError(f"{path}: speed_threshold_m_s must be a positive speed in m/s")
        return cls(
            behaviours=behaviours,
            rest=rest,
            threshold=threshold,
            counts=[int(c) for c in d.get("counts", [])],
            report=dict(d.get("report", {})),
            speed_threshold=speed,
        )


def as_rest_check(value) -> RestCheck | None:
    """A :class:`RestCheck` from an instance, the path of its JSON file, or None (no check)."""
    if value is None or isinstance(value, RestCheck):
        return value
    if isinstance(value, (str, os.PathLike)):
        return RestCheck.load(value)
    raise RestCheckError(f"rest_check must be a RestCheck or the path of its JSON file, got {type(value).__name__}")
