"""Metrics of early classification (Akgun, Tunaoglu & Sahin 2010, section 4), computed from error histories.

A :class:`TrialRecord` keeps one test trial's cumulative errors after every frame (recognizer run with
Upsilon = inf), so that the decision at any Upsilon is found offline by :func:`first_decision_frame`
without running the recognizer again.

- accuracy A: share of trials whose decision is correct (no decision counts as wrong);
- earliness E: mean of (decision frame + 1) / (trimmed motion length), over correct decisions (the paper's
  "percentage completed") and over all decisions;
- HM = 2 A (1 - E) / (A + 1 - E) with E over all decisions;
- forced accuracy: argmax of the signals at 10 %, 20 %, ... of the motion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dmp_recognition.recognition.signals import first_decision_frame

DEFAULT_FRACTIONS = tuple(round(0.1 * k, 1) for k in range(1, 11))
DEFAULT_THRESHOLDS = (
    1.01,
    1.05,
    1.1,
    1.2,
    1.3,
    1.5,
    1.7,
    1.9,
    2.2,
    2.5,
    3.0,
    4.0,
    5.0,
    7.0,
    10.0,
    15.0,
    20.0,
    30.0,
    50.0,
    100.0,
)


@dataclass
class TrialRecord:
    """Error history of one trial.

    Attributes
    ----------
    trial_id : str
    true_label : (str, str)
    labels : list of (str, str)
        Hypothesis labels (columns of ``errors``).
    t : array, shape (F,)
        Frame times from onset, s.
    errors : array, shape (F, H)
        Score after each frame (paper mode: cumulative distance, m; other modes: their score).
    observed : array of bool, shape (F,)
    motion_frames : int
        Trimmed motion length (F), frames.
    """

    trial_id: str
    true_label: tuple
    labels: list
    t: np.ndarray
    errors: np.ndarray
    observed: np.ndarray
    motion_frames: int

    def decision(self, threshold: float) -> tuple[tuple | None, int | None]:
        """(decided label, frame) at ``threshold``; (None, None) when the rule never fires."""
        f = first_decision_frame(self.errors, threshold, self.observed)
        if f is None:
            return None, None
        return self.labels[int(np.argmin(self.errors[f]))], f

    def forced(self, fraction: float) -> tuple:
        """Label with the highest signal after ``fraction`` of the motion (at least one frame)."""
        f = min(self.motion_frames, max(1, int(round(fraction * self.motion_frames)))) - 1
        return self.labels[int(np.argmin(self.errors[f]))]


def record_from_result(result, trial_id: str) -> TrialRecord:
    """A :class:`TrialRecord` from a :class:`~dmp_recognition.recognition.recognizer.RecognitionResult`."""
    return TrialRecord(
        trial_id=trial_id,
        true_label=tuple(result.true_label),
        labels=[tuple(x) for x in result.labels],
        t=result.t - result.t[0],
        errors=result.errors,
        observed=result.observed,
        motion_frames=result.motion_frames,
    )


def harmonic_mean(accuracy: float, earliness: float) -> float:
    """HM = 2 A (1 - E) / (A + 1 - E); 0 when both terms are 0, NaN when E is undefined."""
    if not math.isfinite(earliness):
        return 0.0 if accuracy == 0 else math.nan
    denom = accuracy + (1.0 - earliness)
    return 0.0 if denom <= 0 else 2.0 * accuracy * (1.0 - earliness) / denom


def summarise(records: Sequence[TrialRecord], threshold: float) -> dict:
    """A, E (correct / all decisions), HM, decision count and per-trial decisions at ``threshold``."""
    n = len(records)
    if n == 0:
        raise ValueError("no trial records to summarise")
    correct, frac_correct, frac_all, rows = 0, [], [], []
    for r in records:
        label, frame = r.decision(threshold)
        frac = None if frame is None else (frame + 1) / r.motion_frames
        ok = label is not None and tuple(label) == tuple(r.true_label)
        correct += ok
        if frac is not None:
            frac_all.append(frac)
            if ok:
                frac_correct.append(frac)
        rows.append(
            {
                "trial": r.trial_id,
                "true": list(r.true_label),
                "decided": None if label is None else list(label),
                "frame": frame,
                "fraction": frac,
                "correct": bool(ok),
            }
        )
    A = correct / n
    E_all = float(np.mean(frac_all)) if frac_all else math.nan
    E_correct = float(np.mean(frac_correct)) if frac_correct else math.nan
    return {
        "threshold": threshold,
        "trials": n,
        "decided": len(frac_all),
        "accuracy": A,
        "earliness_correct": E_correct,
        "earliness_all": E_all,
        "hm": harmonic_mean(A, E_all),
        "per_trial": rows,
    }


def sweep(records: Sequence[TrialRecord], thresholds: Sequence[float] = DEFAULT_THRESHOLDS) -> list[dict]:
    """:func:`summarise` at every threshold, without the per-trial rows."""
    out = []
    for th in thresholds:
        s = summarise(records, th)
        s.pop("per_trial")
        out.append(s)
    return out


def best_operating_point(sweep_rows: Sequence[dict]) -> dict:
    """The sweep row with the highest HM (ties: the earlier threshold)."""
    rows = [r for r in sweep_rows if math.isfinite(r["hm"])]
    if not rows:
        return dict(sweep_rows[0])
    return dict(max(rows, key=lambda r: r["hm"]))


def forced_accuracy(records: Sequence[TrialRecord], fractions: Sequence[float] = DEFAULT_FRACTIONS) -> dict:
    """Accuracy of the argmax decision after each fraction of the motion: {fraction: accuracy}."""
    return {float(f): float(np.mean([tuple(r.forced(f)) == tuple(r.true_label) for r in records])) for f in fractions}


def confusion_matrix(records: Sequence[TrialRecord], threshold: float, classes: Sequence[tuple]) -> np.ndarray:
    """Counts, shape (C, C + 1): rows true class, columns decided class, last column "no decision"."""
    index = {tuple(c): k for k, c in enumerate(classes)}
    M = np.zeros((len(classes), len(classes) + 1), dtype=int)
    for r in records:
        label, _ = r.decision(threshold)
        M[index[tuple(r.true_label)], len(classes) if label is None else index[tuple(label)]] += 1
    return M
