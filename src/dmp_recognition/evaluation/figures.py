"""Matplotlib figures of the reproduction (paper figures 5, 6, 7 and table 1) and of the LASA evaluation.

Plotting only: every function takes computed records / sweep rows and writes one PNG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dmp_recognition.recognition.signals import recognition_signals  # noqa: E402


def _label(lab) -> str:
    return f"{lab[0]}({lab[1]})" if lab[1] not in ("origin",) else str(lab[0])


def figure5_signals(records: Sequence, threshold: float, path: str | Path, title: str = "") -> Path:
    """Signals over time (s) for up to nine trials, 3 x 3, decision at ``threshold`` marked."""
    fig, axes = plt.subplots(3, 3, figsize=(12, 9), sharey=True)
    for ax, r in zip(axes.ravel(), records):
        sig = recognition_signals(r.errors)
        for k, lab in enumerate(r.labels):
            ax.plot(r.t, sig[:, k], lw=2.0 if tuple(lab) == tuple(r.true_label) else 1.0, label=_label(lab))
        label, frame = r.decision(threshold)
        if frame is not None:
            ax.axvline(r.t[frame], color="k", ls="--", lw=0.8)
            ok = tuple(label) == tuple(r.true_label)
            ax.text(r.t[frame], 1.02, f"{_label(label)} {'ok' if ok else 'wrong'}", fontsize=8)
        ax.set_title(f"true {_label(r.true_label)} ({r.trial_id})", fontsize=9)
        ax.set_ylim(0, 1.1)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time since onset (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("recognition signal")
    axes[0, 0].legend(fontsize=7, loc="center right")
    fig.suptitle(title or f"Recognition signals (eq. 7); dashed: decision at Upsilon = {threshold}")
    fig.tight_layout()
    return _save(fig, path)


def figure6_sweep(rows: Sequence[dict], path: str | Path, title: str = "", mark: float | None = 1.9) -> Path:
    """Recognition rate and mean decision time (% completed, correct decisions) versus Upsilon."""
    th = [r["threshold"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogx(th, [100 * r["accuracy"] for r in rows], "o-", color="C0", label="recognition rate (%)")
    ax.semilogx(
        th, [100 * r["earliness_correct"] for r in rows], "s-", color="C3", label="decision time (% completed, correct)"
    )
    if mark is not None:
        ax.axvline(mark, color="k", ls=":", lw=0.8)
    ax.set_xlabel("Upsilon (ratio threshold)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title(title or "Recognition rate and decision time vs Upsilon")
    fig.tight_layout()
    return _save(fig, path)


def figure7_histogram(summary: dict, path: str | Path, title: str = "") -> Path:
    """Histogram of decision times (% of the motion completed) at one Upsilon."""
    fr = [100 * row["fraction"] for row in summary["per_trial"] if row["fraction"] is not None]
    ok = [100 * row["fraction"] for row in summary["per_trial"] if row["fraction"] is not None and row["correct"]]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    bins = np.linspace(0, 100, 21).tolist()
    ax.hist(fr, bins=bins, color="C7", label="all decisions")
    ax.hist(ok, bins=bins, color="C0", alpha=0.8, label="correct decisions")
    ax.set_xlabel("decision time (% of the motion completed)")
    ax.set_ylabel("trials")
    ax.legend()
    ax.set_title(title or f"Decision times at Upsilon = {summary['threshold']}")
    fig.tight_layout()
    return _save(fig, path)


def confusion_figure(M: np.ndarray, classes: Sequence[tuple], path: str | Path, title: str = "") -> Path:
    """Confusion matrix heat map (rows true, columns decided, last column no decision)."""
    names = [_label(c) for c in classes] + ["none"]
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.imshow(M, cmap="Blues")
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            ax.text(j, i, str(M[i, j]), ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(names)), names, rotation=45)
    ax.set_yticks(range(len(classes)), names[:-1])
    ax.set_xlabel("decided")
    ax.set_ylabel("true")
    ax.set_title(title or "Confusion matrix")
    fig.tight_layout()
    return _save(fig, path)


def forced_accuracy_figure(curves: dict, path: str | Path, title: str = "") -> Path:
    """Accuracy when forced to decide at 10 %..100 % of the motion; ``curves`` maps a name to {fraction: acc}."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, curve in curves.items():
        f = sorted(curve)
        ax.plot([100 * x for x in f], [100 * curve[x] for x in f], "o-", label=name)
    ax.set_xlabel("% of the motion observed")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Accuracy forced at a fraction of the motion")
    fig.tight_layout()
    return _save(fig, path)


def tradeoff_figure(sweeps: dict, path: str | Path, title: str = "") -> Path:
    """Accuracy against earliness (all decisions) along each method's threshold sweep."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, rows in sweeps.items():
        e = [100 * r["earliness_all"] for r in rows if math.isfinite(r["earliness_all"])]
        a = [100 * r["accuracy"] for r in rows if math.isfinite(r["earliness_all"])]
        ax.plot(e, a, "o-", ms=3, label=name)
    ax.set_xlabel("mean decision time (% of the motion, all decisions)")
    ax.set_ylabel("accuracy (%)")
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Accuracy vs earliness along the threshold sweep")
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def horizon_figure(rows: dict, path: Path, name: str) -> Path:
    """Test A, E (all decisions) and HM against the horizon H at the validation-chosen threshold."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = ("--", "-", ":", "-.")
    for k, (kind, kind_rows) in enumerate(rows.items()):
        style = styles[k % len(styles)]
        H = [r["horizon"] for r in kind_rows]
        ax.plot(H, [100 * r["test"]["accuracy"] for r in kind_rows], "o" + style, color="C0", label=f"{kind} A")
        ax.plot(H, [100 * r["test"]["earliness_all"] for r in kind_rows], "s" + style, color="C3", label=f"{kind} E")
        ax.plot(H, [100 * r["test"]["hm"] for r in kind_rows], "^" + style, color="C2", label=f"{kind} HM x100")
    ax.set_xlabel("horizon H (frames predicted ahead)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{name}: horizon trade-off (test, threshold chosen on validation)")
    fig.tight_layout()
    return _save(fig, path)


def reliability_figure(rel: dict, path: Path, name: str) -> Path:
    """Reliability diagram: accuracy of the top hypothesis against its signal, every observed test frame."""
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    for label, r in rel.items():
        ax.plot(
            [b["confidence"] for b in r["bins"]],
            [b["accuracy"] for b in r["bins"]],
            "o-",
            label=f"{label} (ECE {r['ece']:.3f})",
        )
    ax.set_xlabel("top signal (posterior of the best hypothesis)")
    ax.set_ylabel("fraction of frames where it is the true one")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{name}: reliability of the signals (test)")
    fig.tight_layout()
    return _save(fig, path)
