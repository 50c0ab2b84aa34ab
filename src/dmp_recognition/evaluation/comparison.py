"""Side-by-side comparison of recognizer modes and baselines, written to docs/comparison/.

Protocol (identical for every method):

- training trials = the data set's train split; test trials = its test split (reaching: the generated set,
  seed 2010, 60/40; LASA: demos 0-3 / 4-6);
- the operating point (threshold, and the mode's own parameters such as the horizon) is chosen on a
  *validation* split of the training trials only: the demonstrations the behaviour library held out from
  gradient training (its early-stopping split, stored in the model by trial id). The noise model and its
  temperature are fitted on the same held-out demonstrations. Baselines are fitted on the remaining training
  trials to choose their threshold on that validation split, then refitted on all training trials for the test;
- the chosen point is applied unchanged to the test trials and to the stress variants (several independent draws
  of each random variant, :func:`paired_change_draws`). Test-set optima ("oracle") are reported for reference
  only, never used for a choice;
- the end-point models (onset prior, rest check) are fitted on the gradient-training demonstrations; the prior's
  weight and the rest check's threshold come from the validation demonstrations (:func:`with_onset_prior` tries
  weights offline, exactly as the mode adds them online).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from dmp_recognition.dmp.library import ModelFormatError
from dmp_recognition.evaluation.metrics import (
    TrialRecord,
    best_operating_point,
    forced_accuracy,
    summarise,
    sweep,
)
from dmp_recognition.recognition.recognizer import recognize_trial
from dmp_recognition.recognition.signals import first_decision_frame, recognition_signals

# ln(threshold) from 0.001 to 500: covers summed metres (paper), NLL (calibrated) and baseline scores alike
THRESHOLDS = tuple(float(np.exp(v)) for v in np.logspace(-3, np.log10(500.0), 64))


# ---------------------------------------------------------------------------------------------- records
@dataclass
class ModeRecord(TrialRecord):
    """A :class:`TrialRecord` with the goodness of fit of the best hypothesis after every frame and the reject
    option applied offline exactly as :class:`~dmp_recognition.recognition.extended.ExtendedRecognizer` does
    online (``reject_threshold`` = inf: no reject option)."""

    fit: np.ndarray | None = None
    reject_threshold: float = math.inf
    hold_threshold: float = math.inf  # no decision while the fit statistic exceeds this (inf: no hold)
    rest_misfit: float = math.nan  # smallest rest misfit at the end of the motion, m (NaN: no rest check)
    rest_threshold: float = math.inf  # rest check threshold, m (inf: no rest check)

    def ended_rejected(self) -> bool:
        """True when the rest check at the end of the motion says "no known action"."""
        return bool(np.isfinite(self.rest_misfit) and self.rest_misfit > self.rest_threshold)

    def rejection_frame(self) -> int | None:
        """First frame at which the reject option fires, or None."""
        if not math.isfinite(self.reject_threshold) or self.fit is None:
            return None
        bad = np.flatnonzero(self.observed & (np.nan_to_num(self.fit, nan=-1.0) > self.reject_threshold))
        return int(bad[0]) if bad.size else None

    def decision(self, threshold: float):
        """(label, frame) of the decision that stands at the end of the motion: a decision the rest check
        retracts (the motion ended rejected) counts as none."""
        if self.ended_rejected():
            return None, None
        return self.raw_decision(threshold)

    def raw_decision(self, threshold: float):
        """(label, frame) of the first decision at ``threshold`` (reject option applied, rest check not)."""
        if not math.isfinite(self.reject_threshold) or self.fit is None:
            return super().decision(threshold)
        ok = self.observed & np.isfinite(self.fit) & (self.fit <= min(self.reject_threshold, self.hold_threshold))
        f = first_decision_frame(self.errors, threshold, ok)
        r = self.rejection_frame()
        if f is None or (r is not None and r < f):
            return None, None
        return self.labels[int(np.argmin(self.errors[f]))], f


class _Recorder:
    """Proxy of a recognizer that keeps ``state.fit`` of every frame (recognize_trial drives it)."""

    def __init__(self, rec) -> None:
        self.rec = rec
        self.fits: list = []
        self.speed_threshold = rec.speed_threshold
        self.velocity_window = rec.velocity_window

    def start(self, *a):
        s = self.rec.start(*a)
        self.fits = [s.fit]
        return s

    def update(self, *a):
        s = self.rec.update(*a)
        self.fits.append(s.fit)
        return s

    def finish(self, *a):
        return self.rec.finish(*a)

    def stop(self):
        self.rec.stop()


def mode_records(
    recognizer, trials: Sequence, onset_delay: int = 0, desc: str = "", progress: bool = False
) -> list[ModeRecord]:
    """Score histories of ``trials`` with ``recognizer`` (threshold inf), via ``recognize_trial``; the recognizer's
    reject option and hold (:meth:`~dmp_recognition.recognition.recognizer.OnlineRecognizer.reject_option`) and
    its rest check's threshold are applied (retracted decisions count as none)."""
    out = []
    proxy = _Recorder(recognizer)
    rest = getattr(recognizer, "rest_check", None)
    rest_threshold = math.inf if rest is None else float(rest.threshold)
    reject, hold = recognizer.reject_option()
    for tr in tqdm(trials, desc=desc, disable=not progress, leave=False):
        res = recognize_trial(proxy, tr, onset_delay=onset_delay)  # type: ignore[arg-type]  # a duck-typed proxy
        out.append(
            ModeRecord(
                trial_id=tr.trial_id,
                true_label=tuple(res.true_label or ()),
                labels=[tuple(x) for x in res.labels],
                t=res.t - res.t[0],
                errors=res.errors,
                observed=res.observed,
                motion_frames=res.motion_frames,
                fit=np.asarray(proxy.fits, dtype=float),
                reject_threshold=float(reject),
                hold_threshold=float(hold),
                rest_misfit=res.rest_misfit,
                rest_threshold=rest_threshold,
            )
        )
    return out


def scaled(records: Sequence[ModeRecord], factor: float) -> list[ModeRecord]:
    """Copies with scores multiplied by ``factor`` (a temperature; decisions at threshold**factor equal)."""
    out = []
    for r in records:
        c = copy.copy(r)
        c.errors = r.errors * factor
        out.append(c)
    return out


def _copies(records: Sequence[ModeRecord], **attributes) -> list[ModeRecord]:
    """Shallow copies of ``records`` with ``attributes`` set."""
    out = []
    for r in records:
        c = copy.copy(r)
        for k, v in attributes.items():
            setattr(c, k, v)
        out.append(c)
    return out


def with_reject(records: Sequence[ModeRecord], reject_threshold: float) -> list[ModeRecord]:
    """Copies with the reject option set to ``reject_threshold``."""
    return _copies(records, reject_threshold=float(reject_threshold))


def with_onset_prior(records: Sequence[ModeRecord], trials: Sequence, prior, weight: float) -> list[ModeRecord]:
    """Copies with ``weight`` x the onset-prior cost added to every frame's scores: exactly what the mode's
    ``onset_prior`` / ``onset_prior_weight`` do online (a constant per hypothesis from onset on), without
    re-running the rollouts. ``trials`` must contain the records' trials."""
    from dmp_recognition.recognition.onset_prior import trial_onset

    by_id = {t.trial_id: t for t in trials}
    out = []
    for r in records:
        tr = by_id[r.trial_id]
        x0, k = trial_onset(tr)
        names = list(dict.fromkeys(o for _, o in r.labels))
        goals = np.array([tr.object_position(o, k) for o in names])
        cost = prior.cost(x0, goals, [b for b, _ in r.labels], [names.index(o) for _, o in r.labels])
        c = copy.copy(r)
        c.errors = r.errors + float(weight) * cost[None, :]
        out.append(c)
    return out


# ---------------------------------------------------------------------------------------------- splits
class SplitError(ModelFormatError):
    """The model stores no validation split, or it does not match the training trials given."""


def validation_split(library, train_trials: Sequence) -> tuple[list, list]:
    """(fit, validation) trials: the validation demonstrations the library held out from gradient training.

    The split is the one stored in the model by trial id (:meth:`BehaviourLibrary.validation_ids`), never
    rebuilt from the order of ``train_trials``; raises :class:`SplitError` when the model stores none or when
    a stored id is not among ``train_trials``.
    """
    val_ids = library.validation_ids()
    if val_ids is None:
        raise SplitError(
            "the model stores no validation split by trial id (trained before the split was stored, "
            "or on demonstrations without ids): retrain it"
        )
    missing = sorted(val_ids - {t.trial_id for t in train_trials})
    if missing:
        raise SplitError(
            f"{len(missing)} validation trial(s) of the model are not among the training trials given "
            f"(e.g. {missing[0]!r}): evaluate on the data the model was trained on"
        )
    fit = [t for t in train_trials if t.trial_id not in val_ids]
    val = [t for t in train_trials if t.trial_id in val_ids]
    return fit, val


def library_subset(library, behaviours: Sequence[str]):
    """A library with only ``behaviours`` (same networks: they are trained independently per behaviour); its
    training report, hence its validation split, names only those behaviours."""
    sub = copy.copy(library)
    sub.behaviours_ = [b for b in library.behaviours_ if b in set(behaviours)]
    sub.networks_ = {b: library.networks_[b] for b in sub.behaviours_}
    per = library.training_report_.get("behaviours", {})
    sub.training_report_ = {**library.training_report_, "behaviours": {b: per[b] for b in sub.behaviours_ if b in per}}
    sub._stacked = None
    return sub


# ---------------------------------------------------------------------------------------------- summaries
def choose_threshold(val_records: Sequence[TrialRecord], thresholds: Sequence[float] = THRESHOLDS) -> dict:
    """The validation sweep row with the highest HM (the operating point)."""
    return best_operating_point(sweep(val_records, thresholds))


EARLINESS_BUDGET = 0.30  # the LASA target: decisions at <= 30 % of the motion on average


def choose_threshold_within(
    val_records: Sequence[TrialRecord],
    max_earliness: float = EARLINESS_BUDGET,
    thresholds: Sequence[float] = THRESHOLDS,
) -> dict | None:
    """The validation sweep row with the highest accuracy among those whose mean decision time (E over all
    decisions) is at most ``max_earliness``; ties go to the latest such row (the budget is spent when spending it
    costs no validation accuracy: with a few dozen validation trials accuracy saturates early). None when no
    row qualifies."""
    rows = [
        r
        for r in sweep(val_records, thresholds)
        if math.isfinite(r["earliness_all"]) and r["earliness_all"] <= max_earliness
    ]
    if not rows:
        return None
    top = max(r["accuracy"] for r in rows)
    return dict([r for r in rows if r["accuracy"] == top][-1])


def _slim(s: dict) -> dict:
    return {k: v for k, v in s.items() if k != "per_trial"}


def method_result(
    name: str,
    val_records,
    test_records,
    threshold: float | None = None,
    thresholds: Sequence[float] = THRESHOLDS,
    params: dict | None = None,
) -> dict:
    """Operating point on validation (unless ``threshold`` is fixed), test summary, sweep and forced accuracy."""
    val = (
        _slim(summarise(val_records, threshold))
        if threshold is not None and val_records
        else (choose_threshold(val_records, thresholds) if val_records else None)
    )
    if threshold is None and val is None:
        raise ValueError("method_result: no threshold and no validation records to choose one")
    th = threshold if threshold is not None else val["threshold"]  # type: ignore[index]  # val set just above
    test_sweep = sweep(test_records, thresholds)
    within = choose_threshold_within(val_records, thresholds=thresholds) if val_records else None
    budget = (
        None
        if within is None
        else {
            "threshold": within["threshold"],
            "validation": within,
            "test": _slim(summarise(test_records, within["threshold"])),
        }
    )
    return {
        "name": name,
        "params": params or {},
        "threshold": th,
        "validation": val,
        "test": _slim(summarise(test_records, th)),
        "test_sweep": test_sweep,
        "oracle": best_operating_point(test_sweep),
        "forced": forced_accuracy(test_records),
        "within_budget": budget,
    }


def reliability(records: Sequence[TrialRecord], bins: int = 10) -> dict:
    """Reliability of the top signal over every observed frame: per confidence bin, mean confidence,
    accuracy and count; plus the expected calibration error (ECE)."""
    conf, hit = [], []
    for r in records:
        sig = recognition_signals(r.errors)[r.observed]
        top = np.argmax(sig, axis=1)
        conf.append(sig[np.arange(len(top)), top])
        true = r.labels.index(tuple(r.true_label))
        hit.append(top == true)
    conf, hit = np.concatenate(conf), np.concatenate(hit)
    edges = np.linspace(0, 1, bins + 1)
    rows, ece = [], 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (conf > a) & (conf <= b) if a > 0 else (conf >= a) & (conf <= b)
        if sel.any():
            rows.append(
                {
                    "lo": float(a),
                    "hi": float(b),
                    "confidence": float(conf[sel].mean()),
                    "accuracy": float(hit[sel].mean()),
                    "count": int(sel.sum()),
                }
            )
            ece += sel.mean() * abs(conf[sel].mean() - hit[sel].mean())
    return {"bins": rows, "ece": float(ece), "frames": int(conf.size)}


def reject_threshold_from(records: Sequence[ModeRecord], quantile: float = 0.95, margin: float = 1.25) -> float:
    """Reject threshold from known-behaviour validation records: ``margin`` x the ``quantile`` of each trial's
    largest fit statistic (so about 1 - quantile of known trials would be rejected before the margin)."""
    peaks = [np.nanmax(r.fit) for r in records if r.fit is not None and np.isfinite(r.fit).any()]
    if not peaks:
        return math.inf
    return float(margin * np.quantile(peaks, quantile))


def with_rest_check(records: Sequence[ModeRecord], rest_threshold: float) -> list[ModeRecord]:
    """Copies with the rest check's threshold set to ``rest_threshold`` (m)."""
    return _copies(records, rest_threshold=float(rest_threshold))


def reject_outcome(records: Sequence[ModeRecord], threshold: float, early: float = 0.5) -> dict:
    """Rejected / decided shares of ``records`` and how early the decisions came (fraction of the motion).

    ``flagged``: share whose fit exceeds the reject threshold at any frame, before or after a decision;
    ``ended_rejected``: share the rest check rejects at the end of the motion; ``safe``: share that is rejected
    before a decision, ends rejected, is decided late (after ``early``) or never decided: the criterion for the
    trials of a behaviour left out of the library."""
    n = len(records)
    rej = dec = late = safe = 0
    fr = []
    flagged = sum(r.rejection_frame() is not None for r in records) / n
    ended = sum(r.ended_rejected() for r in records) / n
    for r in records:
        label, f = r.raw_decision(threshold)
        if label is None:
            rej += r.rejection_frame() is not None
            safe += 1
            continue
        dec += 1
        frac = (f + 1) / r.motion_frames
        fr.append(frac)
        late += frac > early
        safe += frac > early or r.ended_rejected()
    return {
        "trials": n,
        "rejected": rej / n,
        "decided": dec / n,
        "decided_early": (dec - late) / n,
        "flagged": flagged,
        "ended_rejected": ended,
        "safe": safe / n,
        "undecided": (n - rej - dec) / n,
        "mean_decision_fraction": float(np.mean(fr)) if fr else math.nan,
    }


def paired_change(clean: Sequence[TrialRecord], stressed: Sequence[TrialRecord], threshold: float) -> dict:
    """Paired accuracy change of the same trials (stress variant vs clean) at ``threshold``.

    Returns the change in accuracy (fraction), the trials correct only when clean (``lost``) and only when
    stressed (``gained``), and the exact two-sided McNemar p-value of the change (binomial test on the
    discordant trials; 1 when there are none). Raises ValueError when the trial ids differ.
    """
    from scipy.stats import binomtest

    a, b = summarise(clean, threshold)["per_trial"], summarise(stressed, threshold)["per_trial"]
    if [r["trial"] for r in a] != [r["trial"] for r in b]:
        raise ValueError("paired_change needs the same trials in the same order")
    lost = sum(x["correct"] and not y["correct"] for x, y in zip(a, b))
    gained = sum(y["correct"] and not x["correct"] for x, y in zip(a, b))
    p = binomtest(lost, lost + gained, 0.5).pvalue if lost + gained else 1.0
    return {"change": (gained - lost) / len(a), "lost": int(lost), "gained": int(gained), "p_mcnemar": float(p)}


def paired_change_draws(clean: Sequence[TrialRecord], draws: Sequence[Sequence[TrialRecord]], threshold: float) -> dict:
    """Paired accuracy change of the same trials over several stress draws at ``threshold``.

    Returns the mean change over the draws (fraction) and its standard error, the mean number of trials lost and
    gained per draw, and ``p``: with one draw the exact McNemar p-value (:func:`paired_change`); with several, the
    Wilcoxon signed-rank p-value of the per-trial change of correctness averaged over the draws (trials are the
    independent units; 1 when nothing changes).
    """
    from scipy.stats import wilcoxon

    per = [paired_change(clean, d, threshold) for d in draws]
    ch = np.array([p["change"] for p in per])
    out = {
        "draws": len(per),
        "change": float(ch.mean()),
        "change_se": float(ch.std(ddof=1) / math.sqrt(len(ch))) if len(ch) > 1 else 0.0,
        "lost": float(np.mean([p["lost"] for p in per])),
        "gained": float(np.mean([p["gained"] for p in per])),
    }
    if len(per) == 1:
        out["p"] = per[0]["p_mcnemar"]
        return out
    base = np.array([r["correct"] for r in summarise(clean, threshold)["per_trial"]], dtype=float)
    stressed = np.mean([[r["correct"] for r in summarise(d, threshold)["per_trial"]] for d in draws], axis=0)
    diff = stressed - base
    out["p"] = float(wilcoxon(diff).pvalue) if np.any(diff != 0) else 1.0
    return out
