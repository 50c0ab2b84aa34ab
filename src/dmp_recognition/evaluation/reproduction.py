"""The reproduction pipeline: train (if needed), run the recognizer over test trials, and write the paper's
figures 5-7, table 1, the A/E/HM metrics and the LASA evaluation as JSON + markdown."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError, demonstrations_from_trials
from dmp_recognition.evaluation import figures
from dmp_recognition.evaluation.metrics import (
    DEFAULT_THRESHOLDS,
    TrialRecord,
    confusion_matrix,
    forced_accuracy,
    record_from_result,
    summarise,
    sweep,
)
from dmp_recognition.preprocessing import DEFAULT_SPEED_THRESHOLD
from dmp_recognition.recognition.recognizer import OnlineRecognizer, recognize_trial

PAPER_THRESHOLD = 1.9


def load_or_train(
    model_dir: str | Path,
    train_trials: Sequence,
    retrain: bool = False,
    progress: bool = True,
    require_split: bool = False,
    **library_kwargs,
) -> tuple[BehaviourLibrary, bool]:
    """Load the library at ``model_dir``, or train it on ``train_trials`` and save it there.

    With ``require_split`` a saved model that stores no validation split by trial id is trained again.
    Returns the library and whether it was trained now.
    """
    model_dir = Path(model_dir)
    if not retrain and (model_dir / "metadata.json").exists():
        try:
            lib = BehaviourLibrary.load(model_dir)
            if not require_split or lib.validation_ids() is not None:
                return lib, False
            print(f"note: retraining {model_dir}: it stores no validation split by trial id")
        except ModelFormatError as exc:
            print(f"note: retraining, the saved model is unusable: {exc}")
    lib = BehaviourLibrary(progress=progress, **library_kwargs).fit(demonstrations_from_trials(train_trials))
    lib.save(model_dir)
    return lib, True


def evaluate_trials(
    library: BehaviourLibrary,
    trials: Sequence,
    make_recognizer: Callable[[BehaviourLibrary], OnlineRecognizer] | None = None,
    onset_delay: int = 0,
    speed_threshold: float | None = None,
    progress: bool = True,
    desc: str = "recognizing",
) -> list[TrialRecord]:
    """Error histories of ``trials`` (recognizer with Upsilon = inf, so any threshold can be applied later);
    episodes are trimmed with ``speed_threshold`` (m/s; default: the one the library was trained with). With a
    recognizer that has a rest check the records are those of the comparison
    (:func:`dmp_recognition.evaluation.comparison.mode_records`): a decision the rest check retracts at the end of
    the motion counts as none, as the node publishes it."""
    if make_recognizer is None:
        from dmp_recognition import preprocessing as pp
        from dmp_recognition.recognition.factory import make_recognizer as factory

        rate = pp.stream_rate(trials)
        rec = factory(library, "paper", threshold=math.inf, rate_hz=rate)
    else:
        rec = make_recognizer(library)
        if getattr(rec, "rest_check", None) is not None:
            from dmp_recognition.evaluation.comparison import mode_records

            if speed_threshold is not None and float(speed_threshold) != float(rec.speed_threshold):
                raise ValueError(
                    f"speed_threshold {speed_threshold} m/s differs from the recognizer's {rec.speed_threshold} m/s"
                )
            return list(mode_records(rec, trials, onset_delay=onset_delay, desc=desc, progress=progress))
    out = []
    for tr in tqdm(trials, desc=desc, disable=not progress, leave=False):
        res = recognize_trial(rec, tr, speed_threshold=speed_threshold, onset_delay=onset_delay)
        out.append(record_from_result(res, tr.trial_id))
    return out


def evaluate_streaming(
    library: BehaviourLibrary,
    trials: Sequence,
    threshold: float = PAPER_THRESHOLD,
    speed_threshold: float | None = None,
) -> dict:
    """Paper mode as the ROS node runs it: every frame of each whole trial (rests included) goes through
    :class:`~dmp_recognition.recognition.episodes.EpisodeRunner` (causal onset and rest detection).

    Decision times are expressed on the same scale as the offline evaluation: (frames from the offline
    trimmed onset to the deciding frame + 1) / trimmed motion length; a decision before the trimmed onset
    counts as 0.
    """
    from dmp_recognition import preprocessing as pp
    from dmp_recognition.evaluation.metrics import harmonic_mean
    from dmp_recognition.recognition.episodes import EpisodeRunner, MotionSegmenter
    from dmp_recognition.recognition.factory import make_recognizer
    from dmp_recognition.recognition.recognizer import model_speed_threshold

    if speed_threshold is None:
        speed_threshold = model_speed_threshold(library)
    correct, fr_all, fr_ok, onset_lag = 0, [], [], []
    for tr in trials:
        run = EpisodeRunner(
            make_recognizer(library, "paper", threshold=threshold, rate_hz=pp.measured_rate(tr.t)),
            MotionSegmenter(speed_threshold),
        )
        objects = {k: tr.object_position(k) for k in tr.objects}
        start, stop = pp.trim_by_speed(tr.t, tr.hand, speed_threshold)
        first = None
        for k, (t, x) in enumerate(zip(tr.t, tr.hand)):
            u = run.push(t, x, objects)
            if u.new_decision is not None and first is None:
                first = (k, u.new_decision, run.recognizer.t0)
        if first is None:
            continue
        k, d, t0 = first
        frac = max(0, k - start + 1) / (stop - start)
        onset_lag.append((t0 - tr.t[start]) * pp.measured_rate(tr.t))
        fr_all.append(frac)
        if (d.behaviour, d.object) == tr.label:
            correct += 1
            fr_ok.append(frac)
    A = correct / len(trials)
    E_all = float(np.mean(fr_all)) if fr_all else math.nan
    return {
        "threshold": threshold,
        "speed_threshold": speed_threshold,
        "trials": len(trials),
        "decided": len(fr_all),
        "accuracy": A,
        "earliness_correct": float(np.mean(fr_ok)) if fr_ok else math.nan,
        "earliness_all": E_all,
        "hm": harmonic_mean(A, E_all),
        "median_onset_lag_frames": float(np.median(onset_lag)) if onset_lag else math.nan,
    }


def pick_nine(records: Sequence[TrialRecord], classes: Sequence[tuple]) -> list[TrialRecord]:
    """Nine trials for figure 5: the first of each class, then the second of the first classes."""
    by_class = {tuple(c): [r for r in records if tuple(r.true_label) == tuple(c)] for c in classes}
    chosen = [v[0] for v in by_class.values() if v]
    for v in by_class.values():
        if len(chosen) >= 9:
            break
        if len(v) > 1:
            chosen.append(v[1])
    return chosen[:9]


def markdown_confusion(M: np.ndarray, classes: Sequence[tuple]) -> str:
    """Table 1 as markdown (rows true class, columns decided class, last column no decision)."""
    names = [f"{b}({o})" for b, o in classes]
    lines = ["| true \\ decided | " + " | ".join(names) + " | none |", "|" + "---|" * (len(names) + 2)]
    for i, n in enumerate(names):
        lines.append(f"| {n} | " + " | ".join(str(v) for v in M[i]) + " |")
    return "\n".join(lines)


def reaching_section(
    records: Sequence[TrialRecord],
    classes: Sequence[tuple],
    out_dir: Path,
    prefix: str = "",
    threshold: float = PAPER_THRESHOLD,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
) -> dict:
    """Figures 5-7, table 1 and metrics for the reaching set; returns the JSON-able section."""
    summary = summarise(records, threshold)
    rows = sweep(records, thresholds)
    M = confusion_matrix(records, threshold, classes)
    forced = forced_accuracy(records)
    wrong_object = sum(1 for row in summary["per_trial"] if row["decided"] and row["decided"][1] != row["true"][1])
    files = {
        "figure5": figures.figure5_signals(
            pick_nine(records, classes), threshold, out_dir / f"{prefix}figure5_signals.png"
        ),
        "figure6": figures.figure6_sweep(rows, out_dir / f"{prefix}figure6_sweep.png", mark=threshold),
        "figure7": figures.figure7_histogram(summary, out_dir / f"{prefix}figure7_histogram.png"),
        "table1": figures.confusion_figure(
            M, classes, out_dir / f"{prefix}table1_confusion.png", title=f"Confusion matrix at Upsilon = {threshold}"
        ),
        "forced": figures.forced_accuracy_figure({"paper mode": forced}, out_dir / f"{prefix}forced_accuracy.png"),
    }
    return {
        "threshold": threshold,
        "summary": summary,
        "sweep": rows,
        "confusion": M.tolist(),
        "classes": [list(c) for c in classes],
        "forced_accuracy": forced,
        "wrong_object_decisions": wrong_object,
        "files": {k: v.name for k, v in files.items()},
    }


def lasa_section(
    records: Sequence[TrialRecord],
    out_dir: Path,
    threshold: float = PAPER_THRESHOLD,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
) -> dict:
    """Forced accuracy at 10 %..100 % and the Upsilon sweep on LASA; returns the JSON-able section."""
    summary = summarise(records, threshold)
    summary.pop("per_trial")
    rows = sweep(records, thresholds)
    forced = forced_accuracy(records)
    files = {
        "forced": figures.forced_accuracy_figure(
            {"paper mode": forced},
            out_dir / "lasa_forced_accuracy.png",
            title="LASA: accuracy forced at a fraction of the motion",
        ),
        "sweep": figures.figure6_sweep(
            rows, out_dir / "lasa_sweep.png", mark=threshold, title="LASA: rate and decision time vs Upsilon"
        ),
    }
    return {
        "threshold": threshold,
        "summary": summary,
        "sweep": rows,
        "forced_accuracy": forced,
        "files": {k: v.name for k, v in files.items()},
    }


def _fmt(x, pct=True) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{100 * x:.1f} %" if pct else f"{x:.3f}"


def markdown_report(report: dict) -> str:
    """The reproduction report as markdown (linked figures are in the same folder)."""
    r = report["reaching"]
    s = r["summary"]
    lines = [
        "# " + report.get("title", "Reproduction of Akgun, Tunaoglu & Sahin (2010) on the generated reaching set"),
        "",
        f"Generated by `{report['command']}` on {report['date']} in {report['seconds']:.0f} s. "
        f"Data: {report['data']}. Model: {report['model']}."
        + (f" Mode parameters: {report['mode_params']}." if report.get("mode_params") else ""),
        "",
        f"## {'Paper mode at Upsilon' if report.get('mode', 'paper') == 'paper' else 'Threshold'} = {r['threshold']}",
        "",
        "| metric | value | paper |",
        "|---|---|---|",
        f"| accuracy A | {_fmt(s['accuracy'])} | 90 % |",
        f"| earliness E, correct decisions (% completed) | {_fmt(s['earliness_correct'])} | 33 % |",
        f"| earliness E, all decisions | {_fmt(s['earliness_all'])} | |",
        f"| harmonic mean HM | {_fmt(s['hm'], False)} | |",
        f"| trials decided | {s['decided']} / {s['trials']} | |",
        f"| wrong-object decisions | {r['wrong_object_decisions']} / {s['trials']} | 2.5 % |",
        "",
        "### Table 1: confusion matrix (rows true, columns decided)",
        "",
        markdown_confusion(np.asarray(r["confusion"]), [tuple(c) for c in r["classes"]]),
        "",
        "### Figure 5: recognition signals of nine test trials",
        "",
        f"![figure 5]({r['files']['figure5']})",
        "",
        "### Figure 6: recognition rate and decision time versus Upsilon",
        "",
        f"![figure 6]({r['files']['figure6']})",
        "",
        "| Upsilon | A | E (correct) | E (all) | HM | decided |",
        "|---|---|---|---|---|---|",
    ]
    for row in r["sweep"]:
        lines.append(
            f"| {row['threshold']} | {_fmt(row['accuracy'])} | {_fmt(row['earliness_correct'])} | "
            f"{_fmt(row['earliness_all'])} | {_fmt(row['hm'], False)} | {row['decided']} |"
        )
    lines += [
        "",
        f"### Figure 7: decision times at Upsilon = {r['threshold']}",
        "",
        f"![figure 7]({r['files']['figure7']})",
        "",
        "### Accuracy forced at a fraction of the motion",
        "",
        "| observed | " + " | ".join(f"{int(100 * f)} %" for f in r["forced_accuracy"]) + " |",
        "|---|" + "---|" * len(r["forced_accuracy"]),
        "| accuracy | " + " | ".join(_fmt(v) for v in r["forced_accuracy"].values()) + " |",
        "",
    ]
    if "streaming" in r:
        st = r["streaming"]
        speed = st.get("speed_threshold", DEFAULT_SPEED_THRESHOLD)
        lines += [
            "### Paper mode as the ROS node runs it (causal onset detection on the whole stream)",
            "",
            "The offline evaluation above starts each episode at the first frame of the motion trimmed "
            f"offline at {speed:g} m/s (as the paper does). The node detects the "
            f"onset causally (line-fit speed over 5 frames above {speed:g} m/s for 3 "
            "frames); that onset comes a median "
            f"{st['median_onset_lag_frames']:.1f} frames later, from a state whose velocity is larger and "
            "less noisy.",
            "",
            f"At Upsilon = {st['threshold']}: A = {_fmt(st['accuracy'])}, E (correct) = "
            f"{_fmt(st['earliness_correct'])}, E (all) = {_fmt(st['earliness_all'])}, HM = "
            f"{_fmt(st['hm'], False)}, {st['decided']} / {st['trials']} decided "
            "(times on the offline trimmed scale).",
            "",
        ]
    if "lasa" in report:
        la = report["lasa"]
        ls = la["summary"]
        lines += [
            "## LASA handwriting (26 shapes, 4 demonstrations to train, 3 to test)",
            "",
            f"At Upsilon = {la['threshold']}: A = {_fmt(ls['accuracy'])}, E (correct) = "
            f"{_fmt(ls['earliness_correct'])}, E (all) = {_fmt(ls['earliness_all'])}, "
            f"HM = {_fmt(ls['hm'], False)}.",
            "",
            "| observed | " + " | ".join(f"{int(100 * f)} %" for f in la["forced_accuracy"]) + " |",
            "|---|" + "---|" * len(la["forced_accuracy"]),
            "| accuracy | " + " | ".join(_fmt(v) for v in la["forced_accuracy"].values()) + " |",
            "",
            f"![LASA forced]({la['files']['forced']})",
            "",
            f"![LASA sweep]({la['files']['sweep']})",
            "",
            "| Upsilon | A | E (correct) | E (all) | HM |",
            "|---|---|---|---|---|",
        ]
        for row in la["sweep"]:
            lines.append(
                f"| {row['threshold']} | {_fmt(row['accuracy'])} | {_fmt(row['earliness_correct'])} | "
                f"{_fmt(row['earliness_all'])} | {_fmt(row['hm'], False)} |"
            )
        lines.append("")
    return "\n".join(lines)


def write_report(report: dict, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.md`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js = out_dir / "report.json"
    js.write_text(json.dumps(report, indent=1, default=float), encoding="utf-8")
    md = out_dir / "report.md"
    md.write_text(markdown_report(report), encoding="utf-8")
    return js, md


def now() -> str:
    """UTC date and time for reports."""
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
