"""Leave-one-behaviour-out runs of every method in the transfer comparison (evaluation/comparison_transfer.py):
the left-out behaviour is unknown to the library, the baselines and the validation split; its trials can only be
decided wrongly, rejected or left undecided; the tables summarise every method over the runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.dmp.library import BehaviourLibrary, demonstrations_from_trials
from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.evaluation import comparison_transfer as ct

pytestmark = pytest.mark.training  # every test here trains networks (or uses a fixture that does)


@pytest.fixture(scope="module")
def setup():
    ts = generate_reaching(ReachingParameters(repetitions=4), seed=11)
    train, test = ts.split("train"), ts.split("test")
    lib = BehaviourLibrary(max_epochs=40, progress=False).fit(demonstrations_from_trials(train))
    return lib, train, test, ts.rate_hz


def test_subset_library_validation_split_names_only_known_behaviours(setup):
    lib, train, _, _ = setup
    left = lib.behaviours_[0]
    sub = cmp.library_subset(lib, lib.behaviours_[1:])
    known = [t for t in train if t.behaviour != left]
    fit, val = cmp.validation_split(sub, known)  # raised SplitError while the left-out ids stayed in the split
    assert val and all(t.behaviour != left for t in val + fit)
    assert sub.validation_ids() < lib.validation_ids()
    assert lib.training_report_["behaviours"].keys() >= {left}  # the full library is untouched


def test_every_method_has_a_leave_one_out_outcome(setup):
    lib, train, test, rate = setup
    left = lib.behaviours_[1]
    run = ct.leave_one_out(lib, train, test, rate, left)
    n_unknown = sum(t.behaviour == left for t in test)
    assert set(run["methods"]) == set(ct.LOBO_METHODS)
    for name, row in run["methods"].items():
        u, k = row["unknown"], row["known"]
        assert u["trials"] == n_unknown and k["trials"] == len(test) - n_unknown, name
        assert u["decided"] + u["rejected"] + u["undecided"] == pytest.approx(1.0), name
        assert 0.0 <= k["accuracy"] <= 1.0
        if name != "fused_reject":
            assert u["rejected"] == 0.0
    # the reject statistic's own columns agree with its row in the per-method table
    assert run["methods"]["fused_reject"]["unknown"]["rejected"] == run["unknown"]["rejected"]
    assert run["methods"]["fused_reject"]["known"]["accuracy"] == run["known_with_reject"]["accuracy"]


def test_lobo_table_spans_every_method_and_run(setup, tmp_path):
    lib, train, test, rate = setup
    sec = ct.transfer_dataset("tiny_1", lib, train, test, rate, leave_out=lib.behaviours_[:2])
    (tmp_path / "tiny_1.json").write_text(json.dumps(sec, default=float), encoding="utf-8")
    md = ct.tables(tmp_path)
    assert "| method (2 runs) | known A | known HM |" in md
    for m in ct.LOBO_METHODS:
        assert f"| {m} | " in md


class _Rec:
    def __init__(self, errors, t):
        self.errors, self.t = errors, t


def _record(slope_after_10: float, frames: int = 30) -> _Rec:
    """Best score growing 1 nat per frame, then ``slope_after_10`` nats per frame after frame 10 (b = 1)."""
    inc = np.where(np.arange(frames) < 10, 1.0, slope_after_10)
    best = np.cumsum(inc)
    return _Rec(np.stack([best, best + 5.0], axis=1), np.arange(frames) / 30.0)


@pytest.mark.parametrize("kind", ["window 5", "cusum 0.5"])
def test_alternative_reject_statistics_rise_only_for_a_worse_fit(kind):
    known = [_record(1.0) for _ in range(3)]
    same, worse = ct.reject_statistic(kind, [_record(1.0), _record(4.0)], known, b=1.0, rate=30.0)
    assert np.all(np.isnan(same[:5])) and np.all(np.isnan(worse[:5]))  # not judged before min_frames
    assert np.nanmax(same) <= 1.0 + 1e-9
    assert np.nanmax(worse[15:]) > 2.0
    if kind.startswith("window"):
        np.testing.assert_allclose(same[5:], 1.0)
        np.testing.assert_allclose(worse[15:], 4.0)


def _mode_record(trial_id, labels, best: int, ratio_by_frame, frames: int = 12):
    """Record whose hypothesis ``best`` scores 1 and every other ``ratio_by_frame[f]`` (the Upsilon ratio)."""
    e = np.ones((frames, len(labels)))
    for f in range(frames):
        e[f] = ratio_by_frame[f]
        e[f, best] = 1.0
    return cmp.ModeRecord(trial_id, ("C", "o"), labels, np.arange(frames) / 30.0, e, np.ones(frames, bool), frames)


def test_identified_by_asks_what_the_full_recognizer_knew_when_the_reduced_one_decided():
    reduced, full = [("A", "o"), ("B", "o")], [("A", "o"), ("B", "o"), ("C", "o")]
    ramp = lambda f_cross: [3.0 if f >= f_cross else 1.2 for f in range(12)]  # noqa: E731  decides at f_cross
    never = [1.2] * 12
    reduced_recs = [
        _mode_record("u1", reduced, 0, ramp(5)),  # decided at frame 5 (wrongly: A)
        _mode_record("u2", reduced, 1, ramp(5)),  # decided at frame 5 (wrongly: B)
        _mode_record("u3", reduced, 0, never),  # never decided
    ]
    full_by_id = {
        "u1": _mode_record("u1", full, 2, ramp(3)),  # C decided at frame 3: identified before frame 5
        "u2": _mode_record("u2", full, 2, ramp(8)),  # C leads from the start but is decided only at frame 8
        "u3": _mode_record("u3", full, 2, ramp(10)),  # C decided at frame 10
    }
    out = ct.identified_by(reduced_recs, 2.0, full_by_id, 2.0, "C")
    assert out["unknown_trials"] == 3
    assert out["decided"] == pytest.approx(2 / 3)
    assert out["identified"] == pytest.approx(1 / 2)
    assert out["leading"] == pytest.approx(1.0)
    assert out["identified_at_end"] == pytest.approx(1.0)
    assert out["decision_fraction"] == pytest.approx(6 / 12)
    full_by_id["u1"] = _mode_record("u1", full, 0, ramp(3))  # the full recognizer calls it A: not identified
    out = ct.identified_by(reduced_recs, 2.0, full_by_id, 2.0, "C")
    assert out["identified"] == 0.0 and out["leading"] == pytest.approx(1 / 2)
    assert out["identified_at_end"] == pytest.approx(2 / 3)


def test_identifiability_run_agrees_with_the_leave_one_out_run(setup):
    lib, train, test, rate = setup
    left = lib.behaviours_[1]
    (row,) = ct.unknown_identifiability(lib, train, test, rate, [left])
    lobo = ct.leave_one_out(lib, train, test, rate, left)
    assert row["left_out"] == left
    assert row["decided"] == pytest.approx(lobo["methods"]["fused (likelihood weight)"]["unknown"]["decided"])
    assert row["rejected_before_decision"] == pytest.approx(lobo["unknown"]["rejected"])
    assert row["known_rejected_before_decision"] == pytest.approx(lobo["known_rejected_before_decision"])
    for key in ("identified", "leading"):
        assert np.isnan(row[key]) or 0.0 <= row[key] <= 1.0
    if row["known_rejected_before_decision"] <= ct.ORACLE_KNOWN_REJECTED:  # the deployed threshold is among those tried
        assert row["oracle_rejected"] >= row["rejected_before_decision"]
    assert 0.0 <= row["oracle_rejected"] <= 1.0
    md = ct.markdown_identifiability([row], ["tiny"])
    assert f"| tiny | {left} | " in md and "| mean (1 runs) |" in md
