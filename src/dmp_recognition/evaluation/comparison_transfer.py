"""Transfer comparison: the recommended mode, the fused mode, paper mode and the baselines on trial folders and
LASA, with leave-one-behaviour-out runs of the reject statistic of mode ``fused_reject`` (docs/comparison/transfer.md).

Protocol (that of :mod:`dmp_recognition.evaluation.comparison`): every operating point, the fused mode's prefix
weight and the reject curve and threshold come from the model's stored validation split (the demonstrations held
out from gradient training); prefix templates and baselines are fitted on the remaining training trials for
validation and on every training trial for the test; the test split is reported. With one behaviour left out,
the library, the templates, the validation trials and every threshold know only the others.

Run::

    python -m dmp_recognition.evaluation.comparison_transfer --data DIR --model MODEL --name NAME --out FOLDER
    python -m dmp_recognition.evaluation.comparison_transfer --lasa --model MODEL --name lasa --out FOLDER
    python -m dmp_recognition.evaluation.comparison_transfer --tables FOLDER     # markdown of every section
    python -m dmp_recognition.evaluation.comparison_transfer --data DIR --model MODEL --name NAME --out FOLDER \
        --reject-variants                           # alternative reject statistics on the leave-out runs
    python -m dmp_recognition.evaluation.comparison_transfer --reject-tables FOLDER  # pooled over the data sets
    python -m dmp_recognition.evaluation.comparison_transfer --data DIR --model MODEL --name NAME --out FOLDER \
        --identifiability                           # what the full recognizer knew when the reduced one decided
    python -m dmp_recognition.evaluation.comparison_transfer --identifiability-tables FOLDER
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition import cumulative_reject as cr
from dmp_recognition.recognition import fusion as fu
from dmp_recognition.recognition.factory import make_recognizer, model_rate
from dmp_recognition.recognition.modes import RECOMMENDED_PARAMETERS
from dmp_recognition.recognition.recognizer import model_speed_threshold

INF = math.inf
DYNAMICS: dict[str, Any] = {k: v for k, v in RECOMMENDED_PARAMETERS.items() if k != "threshold"}


def _fused_records(lib, templates, trials, rate: float, weight: float):
    rec = make_recognizer(
        lib, "fused", rate_hz=rate, templates=templates, prefix_weight=weight, threshold=INF, **DYNAMICS
    )
    return cmp.mode_records(rec, trials)


class FusedRun:
    """Records of the fused mode at weights 0 and 1 on validation and test (every weight follows linearly).

    Parameters
    ----------
    lib : BehaviourLibrary
    fit_trials, val, train, test : lists of Trial
    rate : float
        Stream rate, Hz.
    """

    def __init__(self, lib, fit_trials, val, train, test, rate: float) -> None:
        speed = model_speed_threshold(lib)
        self.lib, self.rate = lib, float(rate)
        self.tv = fu.PrefixTemplates.fit(fit_trials, lib.behaviours_, rate, speed)
        self.tt = fu.PrefixTemplates.fit(train, lib.behaviours_, rate, speed)
        self.v0, self.v1 = (_fused_records(lib, self.tv, val, rate, w) for w in (0.0, 1.0))
        self.e0, self.e1 = (_fused_records(lib, self.tt, test, rate, w) for w in (0.0, 1.0))
        self.cv, self.ct = fu.prefix_components(self.v0, self.v1), fu.prefix_components(self.e0, self.e1)
        leads = int(DYNAMICS["horizon"]) if DYNAMICS["leads"] == "all" else 1
        self.likelihood = fu.likelihood_weight(self.v0, self.v1, leads, lib.dim_)

    def at(self, weight: float) -> tuple[list, list]:
        """(validation, test) records at ``weight`` (1/m)."""
        return fu.with_prefix_weight(self.v0, self.cv, weight), fu.with_prefix_weight(self.e0, self.ct, weight)


def method_records(lib, train, test, rate: float) -> tuple[dict, FusedRun]:
    """Validation and test records of every method: ``{name: (val, test, fixed threshold or None, params)}``
    (thresholds otherwise chosen on validation) and the fused run."""
    from dmp_recognition.baselines import DTWNearestNeighbour, EuclideanKNN, GaussianPrefix

    speed = model_speed_threshold(lib)
    fit_trials, val = cmp.validation_split(lib, train)
    run = FusedRun(lib, fit_trials, val, train, test, rate)
    out: dict = {"recommended": (run.v0, run.e0, None, dict(DYNAMICS))}
    w_l = run.likelihood["weight"]
    out["fused (likelihood weight)"] = (*run.at(w_l), None, {"prefix_weight": w_l, **run.likelihood})
    w_hm, rows = fu.choose_prefix_weight(run.v0, run.v1)
    out["fused (weight by validation HM)"] = (*run.at(w_hm), None, {"prefix_weight": w_hm, "weights": rows})
    pr = make_recognizer(lib, "paper", rate_hz=rate, threshold=INF)
    pv, pt = cmp.mode_records(pr, val), cmp.mode_records(pr, test)
    out["paper (Upsilon 1.9)"] = (pv, pt, 1.9, {})
    out["paper"] = (pv, pt, None, {})
    for cls in (DTWNearestNeighbour, EuclideanKNN, GaussianPrefix):
        bv = cls(speed_threshold=speed).fit(fit_trials).records(val)
        bt = cls(speed_threshold=speed).fit(train).records(test)
        out[cls.name] = (bv, bt, None, {})
    return out, run


def methods(lib, train, test, rate: float) -> tuple[dict, FusedRun]:
    """Every method on one data set: ``{name: method_result}`` and the fused run."""
    recs, run = method_records(lib, train, test, rate)
    out = {
        name: cmp.method_result(name, v, t, threshold=th, params=params) for name, (v, t, th, params) in recs.items()
    }
    return out, run


def decided_outcome(records, threshold: float) -> dict:
    """Shares of ``records`` decided (necessarily wrongly, for a behaviour the method does not know) and
    undecided at ``threshold``; ``rejected`` is 0 (the method has no reject option)."""
    n = len(records)
    dec = sum(r.decision(threshold)[0] is not None for r in records)
    return {"trials": n, "rejected": 0.0, "decided": dec / n, "undecided": (n - dec) / n}


def _lobo_row(known_records, unknown, threshold: float, unknown_outcome: dict) -> dict:
    return {
        "threshold": threshold,
        "known": cmp._slim(cmp.summarise(known_records, threshold)),
        "unknown": {k: unknown_outcome[k] for k in ("trials", "rejected", "decided", "undecided")},
    }


def leave_one_out(lib, train, test, rate: float, behaviour: str) -> dict:
    """``behaviour`` left out of the library, templates, baselines and validation: every method (operating
    points from the known validation trials) and the fused mode with the reject statistic of ``fused_reject``
    (curve and threshold from the known validation trials), their test outcome on the unknown and on the known
    trials (``methods``: per method, the known trials' summary and the unknown trials' decided / rejected /
    undecided shares)."""
    known_b = [b for b in lib.behaviours_ if b != behaviour]
    sub = cmp.library_subset(lib, known_b)
    known = lambda ts: [t for t in ts if t.behaviour != behaviour]  # noqa: E731
    recs, run = method_records(sub, known(train), test, rate)
    is_unknown = lambda r: r.true_label[0] == behaviour  # noqa: E731
    per: dict = {}
    for name, (v, t, fixed, _) in recs.items():
        th_m = fixed if fixed is not None else cmp.choose_threshold(v)["threshold"]
        unk = [r for r in t if is_unknown(r)]
        per[name] = _lobo_row([r for r in t if not is_unknown(r)], unk, th_m, decided_outcome(unk, th_m))
    w = run.likelihood["weight"]
    rv, rt = run.at(w)
    th = cmp.choose_threshold(rv)["threshold"]
    curve = cr.fit_curve(rv, run.likelihood["residual_mean_m"], model_rate(lib))
    c = cmp.reject_threshold_from(cr.with_ratio(rv, curve))
    rt_rej = cr.with_ratio(rt, curve, reject_threshold=c)
    unknown = [r for r in rt_rej if is_unknown(r)]
    known_r = [r for r in rt_rej if not is_unknown(r)]
    known_plain = [r for r in rt if not is_unknown(r)]
    unknown_plain = cr.with_ratio([r for r in rt if is_unknown(r)], curve)
    k_out = cmp.reject_outcome(known_r, th)
    u_out = cmp.reject_outcome(unknown, th)
    per["fused_reject"] = _lobo_row(known_r, unknown, th, u_out)
    return {
        "left_out": behaviour,
        "prefix_weight": w,
        "threshold": th,
        "reject_threshold": c,
        "unknown": u_out,
        "unknown_without_reject": cmp.reject_outcome(unknown_plain, th),
        "known_rejected_before_decision": k_out["rejected"],
        "known_flagged": k_out["flagged"],
        "known_with_reject": cmp._slim(cmp.summarise(known_r, th)),
        "known_without_reject": cmp._slim(cmp.summarise(known_plain, th)),
        "methods": per,
    }


# ------------------------------------------------------------------ alternative reject statistics (measured, dropped)
def _increments(r, b: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-model-frame increase of the best hypothesis' fused score in nats (>= 0) and the model frame index."""
    best = r.errors.min(axis=1) / b
    k = np.rint(np.asarray(r.t) * rate).astype(int)
    return np.maximum(np.diff(best, prepend=0.0) / np.maximum(np.diff(k, prepend=-1), 1), 0.0), k


def _median_curve(series) -> np.ndarray:
    K = max(int(k.max()) for _, k in series) + 1
    grid = np.full((len(series), K), np.nan)
    for row, (d, k) in zip(grid, series):
        row[k] = d
        for i in range(1, K):  # frames without a record and ended trials hold the previous value
            if not np.isfinite(row[i]):
                row[i] = row[i - 1]
    return np.maximum(np.nanmedian(grid, axis=0), 1e-9)


def _window(d: np.ndarray, W: int) -> np.ndarray:
    c = np.cumsum(d)
    out = c.copy()
    out[W:] = c[W:] - c[:-W]
    return out / np.minimum(np.arange(1, len(d) + 1), W)


def reject_statistic(kind: str, records, known_val, b: float, rate: float, min_frames: int = cr.DEFAULT_MIN_FRAMES):
    """Alternative fit statistics of fused-mode records, calibrated on ``known_val`` (b: residual scale, m; rate:
    model rate, Hz): ``"window W"`` (mean per-frame excess NLL over the last W model frames over its median on
    known validation) or ``"cusum K"`` (CUSUM of that ratio minus 1 + K, clipped at 0)."""
    name, arg = kind.split()
    if name == "window":
        c = _median_curve([(_window(d, int(arg)), k) for d, k in (_increments(r, b, rate) for r in known_val)])
    else:
        c = _median_curve([_increments(r, b, rate) for r in known_val])
    out = []
    for r in records:
        d, k = _increments(r, b, rate)
        ck = c[np.clip(k, 0, len(c) - 1)]
        if name == "window":
            s = _window(d, int(arg)) / ck
        else:
            s = np.zeros(len(d))
            acc = 0.0
            for i, x in enumerate(d / ck - 1.0 - float(arg)):
                acc = max(0.0, acc + x)
                s[i] = acc
        out.append(np.where(k >= int(min_frames), s, np.nan))
    return out


REJECT_VARIANTS = ("cumulative ratio", "cumulative ratio, hold", "window 5", "window 10", "cusum 0.5", "cusum 1")


def reject_variants(lib, train, test, rate: float, behaviours) -> list:
    """Per left-out behaviour and statistic (:data:`REJECT_VARIANTS`, the first the kept one of ``fused_reject``):
    unknown trials rejected before a decision, flagged at any frame and decided (wrongly), known trials rejected
    before a decision and their accuracy, each statistic's threshold from known validation trials as for
    ``fused_reject``; ``", hold"``: no decision while the statistic is above the 95 % quantile of the known
    validation trials' peaks (the reject threshold without its margin)."""
    import copy

    def armed(recs, fits, c=INF, hold=INF):
        out = []
        for r, f in zip(recs, fits):
            x = copy.copy(r)
            x.fit, x.reject_threshold, x.hold_threshold = f, float(c), float(hold)
            out.append(x)
        return out

    rows = []
    for beh in behaviours:
        sub = cmp.library_subset(lib, [x for x in lib.behaviours_ if x != beh])
        known = [t for t in train if t.behaviour != beh]
        fit_trials, val = cmp.validation_split(sub, known)
        run = FusedRun(sub, fit_trials, val, known, test, rate)
        rv, rt = run.at(run.likelihood["weight"])
        th = cmp.choose_threshold(rv)["threshold"]
        b, mrate = run.likelihood["residual_mean_m"], model_rate(lib)
        curve = cr.fit_curve(rv, b, mrate)
        for kind in REJECT_VARIANTS:
            if kind.startswith("cumulative ratio"):
                fv, ft = cr.fit_ratio(rv, curve), cr.fit_ratio(rt, curve)
            else:
                fv, ft = reject_statistic(kind, rv, rv, b, mrate), reject_statistic(kind, rt, rv, b, mrate)
            hold = cmp.reject_threshold_from(armed(rv, fv), margin=1.0) if kind.endswith(", hold") else INF
            rej = armed(rt, ft, cmp.reject_threshold_from(armed(rv, fv)), hold)
            u = cmp.reject_outcome([r for r in rej if r.true_label[0] == beh], th)
            kn = [r for r in rej if r.true_label[0] != beh]
            k = cmp.reject_outcome(kn, th)
            rows.append({
                "left_out": beh, "statistic": kind, "unknown_rejected": u["rejected"], "unknown_flagged": u["flagged"],
                "unknown_decided": u["decided"], "known_rejected": k["rejected"],
                "known_accuracy": cmp.summarise(kn, th)["accuracy"],
            })  # fmt: skip
    return rows


def _mean_max(rows: list, key: str) -> str:
    return f"{100 * np.mean([r[key] for r in rows]):.1f} (max {100 * max(r[key] for r in rows):.1f})"


def markdown_reject_variants(rows: list) -> str:
    """Mean (max) over the runs of each statistic's outcome, %."""
    lines = [
        f"| statistic ({len(rows) // len(REJECT_VARIANTS)} runs) | unknown rejected before decision | "
        "unknown flagged at any frame | unknown decided | known rejected before decision | known A |",
        "|---|---|---|---|---|---|",
    ]
    for kind in REJECT_VARIANTS:
        rs = [r for r in rows if r["statistic"] == kind]
        lines.append(
            f"| {kind} | {_mean_max(rs, 'unknown_rejected')} | {_mean_max(rs, 'unknown_flagged')} | "
            f"{_mean_max(rs, 'unknown_decided')} | {_mean_max(rs, 'known_rejected')} | "
            f"{100 * np.mean([r['known_accuracy'] for r in rs]):.1f} |"
        )
    return "\n".join(lines)


# ------------------------------------------------------- how far the data allow an unknown action to be caught
def identified_by(unknown_reduced, threshold: float, full_by_id: dict, full_threshold: float, behaviour: str) -> dict:
    """How many of the unknown trials the reduced recognizer (``behaviour`` left out) decides had already shown
    themselves to be ``behaviour`` when it decided, judged by the full recognizer (which knows it) on the same
    trial: ``identified`` (the full recognizer's decision at ``full_threshold``, correct behaviour, at or before
    that frame), ``leading`` (its best hypothesis at that frame is ``behaviour``, whatever the margin), as shares
    of the decided unknown trials; ``identified_at_end``: share of every unknown trial the full recognizer
    ever decides correctly. ``full_by_id``: the full recognizer's records by trial id."""
    decided = identified = leading = 0
    at_end = 0
    frames = []
    for r in unknown_reduced:
        full = full_by_id[r.trial_id]
        label_full, f_full = full.raw_decision(full_threshold)
        at_end += label_full is not None and label_full[0] == behaviour
        label, f = r.raw_decision(threshold)
        if label is None:
            continue
        decided += 1
        frames.append((f + 1) / r.motion_frames)
        identified += label_full is not None and label_full[0] == behaviour and f_full <= f
        leading += full.labels[int(np.argmin(full.errors[f]))][0] == behaviour
    n = len(unknown_reduced)
    return {
        "unknown_trials": n,
        "decided": decided / n,
        "identified": identified / decided if decided else math.nan,
        "leading": leading / decided if decided else math.nan,
        "identified_at_end": at_end / n,
        "decision_fraction": float(np.median(frames)) if frames else math.nan,
    }


ORACLE_KNOWN_REJECTED = 0.05  # the largest share of known test trials the oracle threshold may reject


def unknown_identifiability(lib, train, test, rate: float, behaviours) -> list:
    """Per left-out behaviour: :func:`identified_by` for the fused mode at its likelihood weight (every operating
    point from the validation split, as in :func:`leave_one_out`) and, from the same run, the shares of unknown and
    known test trials the reject statistic of ``fused_reject`` rejects before a decision at its calibrated
    threshold (``rejected_before_decision``, ``known_rejected_before_decision``) and at an oracle threshold
    (``oracle_rejected``: the most unknown trials rejected before a decision by any threshold that rejects at most
    :data:`ORACLE_KNOWN_REJECTED` of the known test trials, the deployed threshold among those tried).

    The full recognizer's view says how far an unknown trial had shown itself to be something else when the
    reduced recognizer decided. A reject statistic knows nothing of the left-out behaviour: it can only catch the
    trials that by then fit every known one worse than known trials do, and the oracle column says how many of
    those its threshold could catch at best."""
    fit_trials, val = cmp.validation_split(lib, train)
    full = FusedRun(lib, fit_trials, val, train, test, rate)
    fv, ft = full.at(full.likelihood["weight"])
    full_by_id = {r.trial_id: r for r in ft}
    full_th = cmp.choose_threshold(fv)["threshold"]
    rows = []
    for beh in behaviours:
        sub = cmp.library_subset(lib, [x for x in lib.behaviours_ if x != beh])
        known = [t for t in train if t.behaviour != beh]
        run = FusedRun(sub, *cmp.validation_split(sub, known), known, test, rate)
        rv, rt = run.at(run.likelihood["weight"])
        th = cmp.choose_threshold(rv)["threshold"]
        curve = cr.fit_curve(rv, run.likelihood["residual_mean_m"], model_rate(lib))
        unknown = [r for r in rt if r.true_label[0] == beh]
        row = {"left_out": beh, **identified_by(unknown, th, full_by_id, full_th, beh)}
        deployed = cmp.reject_threshold_from(cr.with_ratio(rv, curve))
        best = 0.0
        for c in np.unique(np.append(np.geomspace(1.0, 20.0, 61), deployed)):
            rej = cr.with_ratio(rt, curve, reject_threshold=float(c))
            u = cmp.reject_outcome([r for r in rej if r.true_label[0] == beh], th)["rejected"]
            k = cmp.reject_outcome([r for r in rej if r.true_label[0] != beh], th)["rejected"]
            if c == deployed:
                row["rejected_before_decision"], row["known_rejected_before_decision"] = u, k
            if k <= ORACLE_KNOWN_REJECTED:
                best = max(best, u)
        row["oracle_rejected"] = best
        rows.append(row)
    return rows


def markdown_identifiability(rows: list, names: list | None = None) -> str:
    """One line per leave-out run (``names``: its data set, same order) and the mean over the runs, %."""
    names = names or [""] * len(rows)
    cols = (
        "decided",
        "identified",
        "leading",
        "identified_at_end",
        "rejected_before_decision",
        "known_rejected_before_decision",
        "oracle_rejected",
    )
    lines = [
        "| data | left out | unknown decided | of those, identified by then | of those, leading by then | "
        "identified by the end | unknown rejected before decision | known rejected before decision | "
        f"unknown rejected at the oracle threshold (known <= {100 * ORACLE_KNOWN_REJECTED:.0f} %) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    pct = lambda v: "-" if not np.isfinite(v) else f"{100 * v:.1f}"  # noqa: E731
    for name, r in zip(names, rows):
        cells = " | ".join(pct(r[c]) for c in cols)
        lines.append(f"| {name} | {r['left_out']} | {cells} |")
    means = " | ".join(pct(np.nanmean([r[c] for r in rows])) for c in cols)
    lines.append(f"| mean ({len(rows)} runs) | | {means} |")
    return "\n".join(lines)


def transfer_dataset(name: str, lib, train, test, rate: float, leave_out=None) -> dict:
    """Every method (:func:`methods`) and the leave-one-behaviour-out runs (``leave_out``: behaviours, default
    all) on one data set; returns the JSON-able section (records dropped)."""
    t0 = time.perf_counter()
    res, _ = methods(lib, train, test, rate)
    slim = {m: {k: v for k, v in r.items() if k != "test_sweep"} for m, r in res.items()}
    behaviours = list(lib.behaviours_ if leave_out is None else leave_out)
    lobo = [leave_one_out(lib, train, test, rate, b) for b in behaviours]
    return {
        "name": name,
        "rate_hz": rate,
        "train": len(train),
        "test": len(test),
        "methods": slim,
        "leave_one_out": lobo,
        "seconds": time.perf_counter() - t0,
    }


def stress(lib, train, test, rate: float, sec: dict, draws: int = 2) -> dict:
    """Accuracy change of the recommended mode, the fused mode (likelihood weight) and 1-NN DTW under marker noise
    x5 and a time warp x0.7-1.4 of the same test trials (``draws`` draws each), at the operating points of
    ``sec`` (chosen on clean validation): {variant: {method: {"accuracy", "change", "change_se"}}}."""
    from dmp_recognition.baselines import DTWNearestNeighbour
    from dmp_recognition.evaluation.stress import stress_draws

    speed = model_speed_threshold(lib)
    tt = fu.PrefixTemplates.fit(train, lib.behaviours_, rate, speed)
    w = sec["methods"]["fused (likelihood weight)"]["params"]["prefix_weight"]
    th = {m: sec["methods"][m]["threshold"] for m in ("recommended", "fused (likelihood weight)", "1-NN DTW")}
    dtw = DTWNearestNeighbour(speed_threshold=speed).fit(train)
    clean0, clean1 = (_fused_records(lib, tt, test, rate, x) for x in (0.0, 1.0))
    clean = {
        "recommended": clean0,
        "fused (likelihood weight)": fu.with_prefix_weight(clean0, fu.prefix_components(clean0, clean1), w),
        "1-NN DTW": dtw.records(test),
    }
    out: dict = {}
    sets = stress_draws(test, draws=draws)
    for name, runs in sets.items():
        if not (name.startswith("marker noise") or name.startswith("speed")):
            continue
        per: dict = {m: [] for m in th}
        for trials, delay in runs:
            r0 = cmp.mode_records(
                make_recognizer(lib, "fused", rate_hz=rate, templates=tt, prefix_weight=0.0, threshold=INF, **DYNAMICS),
                trials,
                onset_delay=delay,
            )
            r1 = cmp.mode_records(
                make_recognizer(lib, "fused", rate_hz=rate, templates=tt, prefix_weight=1.0, threshold=INF, **DYNAMICS),
                trials,
                onset_delay=delay,
            )
            per["recommended"].append(r0)
            per["fused (likelihood weight)"].append(fu.with_prefix_weight(r0, fu.prefix_components(r0, r1), w))
            per["1-NN DTW"].append(dtw.records(trials, delay))
        out[name] = {}
        for m, rs in per.items():
            ch = cmp.paired_change_draws(clean[m], rs, th[m])
            acc = float(np.mean([cmp.summarise(r, th[m])["accuracy"] for r in rs]))
            out[name][m] = {"accuracy": acc, "change": ch["change"], "change_se": ch["change_se"]}
    return out


def markdown_stress(sections: list) -> str:
    """Stress table: accuracy and paired change (points) per data set, variant and method."""
    lines = ["| data | variant | recommended | fused (likelihood weight) | 1-NN DTW |", "|---|---|---|---|---|"]
    for s in sections:
        for v, row in s.get("stress", {}).items():
            cells = [
                f"{100 * row[m]['accuracy']:.1f} % ({100 * row[m]['change']:+.1f} ± {100 * row[m]['change_se']:.1f})"
                for m in ("recommended", "fused (likelihood weight)", "1-NN DTW")
            ]
            lines.append(f"| {s['name']} | {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


HEADLINE = (
    "recommended",
    "fused (likelihood weight)",
    "fused (weight by validation HM)",
    "paper",
    "paper (Upsilon 1.9)",
    "1-NN DTW",
    "k-NN Euclidean",
    "Gaussian prefix",
)


def markdown_table(sections: list) -> str:
    """Method table of one data set over its seeds: A / E (all) / HM / forced at 100 % per seed, mean."""
    head = (
        "| method | "
        + " | ".join(f"{s['name']}: A / E / HM / forced 100 %" for s in sections)
        + " | mean HM | mean forced 100 % |"
    )
    lines = [head, "|---|" + "---|" * (len(sections) + 2)]
    for m in HEADLINE:
        cells, hms, fs = [], [], []
        for s in sections:
            r = s["methods"][m]
            t, f = r["test"], r["forced"][1.0] if 1.0 in r["forced"] else r["forced"]["1.0"]
            cells.append(f"{100 * t['accuracy']:.1f} / {100 * t['earliness_all']:.1f} / {t['hm']:.3f} / {100 * f:.1f}")
            hms.append(t["hm"])
            fs.append(f)
        spread = (max(hms) - min(hms)) / 2
        lines.append(
            f"| {m} | " + " | ".join(cells) + f" | {np.mean(hms):.3f} ± {spread:.3f} | "
            f"{100 * np.mean(fs):.1f} ± {100 * (max(fs) - min(fs)) / 2:.1f} |"
        )
    return "\n".join(lines)


def markdown_lobo(sections: list) -> str:
    """Leave-one-behaviour-out table: unknown trials rejected before a decision / decided; known trials wrongly
    rejected before a decision; known accuracy with and without the reject statistic."""
    lines = [
        "| data | left out | unknown rejected before decision | unknown decided (without reject) | "
        "unknown flagged at any frame | known rejected before decision | known flagged at any frame | "
        "known A with / without reject |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in sections:
        for r in s["leave_one_out"]:
            lines.append(
                f"| {s['name']} | {r['left_out']} | {100 * r['unknown']['rejected']:.1f} % | "
                f"{100 * r['unknown']['decided']:.1f} % ({100 * r['unknown_without_reject']['decided']:.1f} %)"
                f" | {100 * r['unknown']['flagged']:.1f} % | "
                f"{100 * r['known_rejected_before_decision']:.1f} % | "
                f"{100 * r['known_flagged']:.1f} % | "
                f"{100 * r['known_with_reject']['accuracy']:.1f} / "
                f"{100 * r['known_without_reject']['accuracy']:.1f} % |"
            )
    return "\n".join(lines)


LOBO_METHODS = HEADLINE + ("fused_reject",)


def _spread(values) -> str:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return "-"
    return f"{np.mean(v):.3f} ({min(v):.3f}-{max(v):.3f})"


def _pct_spread(values) -> str:
    v = [100 * x for x in values]
    return f"{np.mean(v):.1f} ({min(v):.1f}-{max(v):.1f})"


def markdown_lobo_methods(sections: list) -> str:
    """Leave-one-behaviour-out table of every method over the runs of ``sections`` (every left-out behaviour and
    seed): known-trial A (%) and HM, unknown trials decided / rejected before a decision / undecided (%); mean
    (min-max over the runs)."""
    runs = [r for s in sections for r in s["leave_one_out"] if "methods" in r]
    lines = [
        f"| method ({len(runs)} runs) | known A | known HM | unknown decided | unknown rejected before decision | "
        "unknown undecided |",
        "|---|---|---|---|---|---|",
    ]
    if not runs:
        return ""
    for m in LOBO_METHODS:
        rows = [r["methods"][m] for r in runs if m in r["methods"]]
        if not rows:
            continue
        lines.append(
            f"| {m} | {_pct_spread([x['known']['accuracy'] for x in rows])} | "
            f"{_spread([x['known']['hm'] for x in rows])} | {_pct_spread([x['unknown']['decided'] for x in rows])}"
            f" | {_pct_spread([x['unknown']['rejected'] for x in rows])} | "
            f"{_pct_spread([x['unknown']['undecided'] for x in rows])} |"
        )
    return "\n".join(lines)


def tables(folder) -> str:
    """Markdown tables of every section in ``folder`` (``<name>.json``), one per data set family (the name
    without its trailing ``_<seed>``): methods over the seeds, then the leave-one-behaviour-out runs."""
    secs = [json.loads(f.read_text(encoding="utf-8")) for f in sorted(Path(folder).glob("*.json"))]
    families: dict = {}
    for s in secs:
        head, _, tail = s["name"].rpartition("_")
        families.setdefault(head if tail.isdigit() else s["name"], []).append(s)
    out = []
    for fam, group in families.items():
        out += [f"### {fam}", "", markdown_table(group), "", markdown_lobo(group), ""]
        lobo = markdown_lobo_methods(group)
        if lobo:
            out += [lobo, ""]
        if any("stress" in g for g in group):
            out += [markdown_stress(group), ""]
    return "\n".join(out)


def main(argv: list | None = None) -> int:
    """Entry point: one data set (trial folder or LASA) into ``--out/<name>.json``, or ``--tables FOLDER``."""
    from dmp_recognition.dmp.library import BehaviourLibrary

    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--tables"] and len(argv) == 2:
        print(tables(argv[1]))
        return 0
    if argv[:1] == ["--reject-tables"] and len(argv) == 2:  # every --reject-variants file of a folder, pooled
        files = sorted(Path(argv[1]).glob("*.json"))
        print(markdown_reject_variants([r for f in files for r in json.loads(f.read_text(encoding="utf-8"))]))
        return 0
    if argv[:1] == ["--identifiability-tables"] and len(argv) == 2:  # every --identifiability file, pooled
        files = sorted(Path(argv[1]).glob("*.json"))
        runs = [(f.stem, r) for f in files for r in json.loads(f.read_text(encoding="utf-8"))]
        print(markdown_identifiability([r for _, r in runs], [n for n, _ in runs]))
        return 0
    if argv[:1] == ["--stress"] and len(argv) == 4:  # --stress DATA MODEL SECTION.json: adds the stress rows
        from dmp_recognition.datasets.trials import read_trials

        lib = BehaviourLibrary.load(argv[2])
        ts = read_trials(argv[1])
        path = Path(argv[3])
        sec = json.loads(path.read_text(encoding="utf-8"))
        sec["stress"] = stress(lib, ts.split("train"), ts.split("test"), ts.rate_hz, sec)
        path.write_text(json.dumps(sec, indent=1, default=float), encoding="utf-8")
        print(markdown_stress([sec]))
        return 0
    p = argparse.ArgumentParser(prog="comparison_transfer", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="trial folder (manifest.json) with train and test splits")
    src.add_argument("--lasa", action="store_true", help="LASA handwriting (demos 0-3 train, 4-6 test)")
    p.add_argument("--model", required=True, help="model folder trained on the train split")
    p.add_argument("--name", required=True, help="data set name (file name of the section)")
    p.add_argument("--out", required=True, help="folder of the JSON sections")
    p.add_argument("--leave-out", nargs="*", default=None, help="behaviours to leave out (default: all)")
    p.add_argument("--prefix-tempos", type=float, nargs="+", default=None, help="prefix tempo grid of the fused mode")
    p.add_argument(
        "--reject-variants", action="store_true", help="only the reject statistics on the leave-out runs (JSON)"
    )
    p.add_argument(
        "--identifiability",
        action="store_true",
        help="only how many decided unknown trials the full recognizer had identified by then (JSON)",
    )
    a = p.parse_args(argv)
    if a.prefix_tempos:
        DYNAMICS["prefix_tempos"] = tuple(a.prefix_tempos)
    lib = BehaviourLibrary.load(a.model)
    if a.lasa:
        from dmp_recognition.datasets.lasa import load_lasa

        ts = load_lasa()
    else:
        from dmp_recognition.datasets.trials import read_trials

        ts = read_trials(a.data)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.reject_variants:
        rows = reject_variants(lib, ts.split("train"), ts.split("test"), ts.rate_hz, a.leave_out or lib.behaviours_)
        (out / f"{a.name}.json").write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
        print(markdown_reject_variants(rows))
        return 0
    if a.identifiability:
        rows = unknown_identifiability(
            lib, ts.split("train"), ts.split("test"), ts.rate_hz, a.leave_out or lib.behaviours_
        )
        (out / f"{a.name}.json").write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
        print(markdown_identifiability(rows, [a.name] * len(rows)))
        return 0
    sec = transfer_dataset(a.name, lib, ts.split("train"), ts.split("test"), ts.rate_hz, a.leave_out)
    sec["command"] = "python -m dmp_recognition.evaluation.comparison_transfer " + " ".join(argv)
    (out / f"{a.name}.json").write_text(json.dumps(sec, indent=1, default=float), encoding="utf-8")
    print(markdown_table([sec]))
    print(markdown_lobo([sec]))
    print(markdown_lobo_methods([sec]))
    print(f"{a.name}: {sec['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
