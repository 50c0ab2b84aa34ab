"""The console's trial folder: demonstrations per class, duplicate recordings, removing a recording.

Pure functions over the on-disk trial format (:mod:`dmp_recognition.datasets.trials`); no ROS, no textual.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from dmp_recognition.datasets.trials import TrialFormatError, read_manifest, read_trials

DUPLICATE_TOLERANCE_M = 1e-4  # two trials whose hand positions all agree within 0.1 mm are the same recording
MIN_PER_CLASS_REASON = (
    "the paper trained on 30 demonstrations per behaviour and object (50 repetitions, 60 % "
    "for training); see the learning curve in docs/lab_setup.md"
)


def class_counts(folder: str | os.PathLike) -> dict:
    """``{(behaviour, object): trials}`` of the folder's labelled trials ({} without a readable manifest)."""
    try:
        entries = read_manifest(folder)["trials"]
    except TrialFormatError:
        return {}
    counts: dict = {}
    for e in entries:
        if e.get("behaviour") is not None and e.get("object") is not None:
            key = (str(e["behaviour"]), str(e["object"]))
            counts[key] = counts.get(key, 0) + 1
    return counts


def find_duplicate(folder: str | os.PathLike, trial_id: str, tolerance_m: float = DUPLICATE_TOLERANCE_M) -> str | None:
    """Id of an earlier trial of ``folder`` with the same hand trajectory as ``trial_id`` (same number of frames,
    same occlusions, every position within ``tolerance_m`` metres), or None."""
    try:
        trials = read_trials(folder).trials
    except TrialFormatError:
        return None
    k = next((i for i, t in enumerate(trials) if t.trial_id == trial_id), None)
    if k is None:
        return None
    new = trials[k]
    mask = np.isfinite(new.hand)
    for other in trials[:k]:
        if other.hand.shape != new.hand.shape:
            continue
        if np.array_equal(np.isfinite(other.hand), mask) and np.all(
            np.abs(other.hand[mask] - new.hand[mask]) <= tolerance_m
        ):
            return other.trial_id
    return None


def remove_trial(folder: str | os.PathLike, trial_id: str) -> int:
    """Remove ``trial_id`` from ``folder``: its manifest entry, its CSV and its raw log. Returns the trials left.

    Raises ``TrialFormatError`` when the folder or the trial is not there.
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    entry = next((e for e in manifest["trials"] if e.get("id") == trial_id), None)
    if entry is None:
        raise TrialFormatError(f"{folder} has no trial {trial_id!r}")
    manifest["trials"] = [e for e in manifest["trials"] if e is not entry]
    fd, tmp = tempfile.mkstemp(prefix="manifest.", suffix=".json", dir=folder)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
    os.replace(tmp, folder / "manifest.json")  # the folder stays readable whatever happens next
    for rel in (entry.get("file"), (entry.get("meta") or {}).get("source_log")):
        if rel:
            (folder / rel).unlink(missing_ok=True)
    return len(manifest["trials"])
