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
