"""Rate, units and thresholds are data: the same trials at 30, 60, 100 and 120 Hz give the same accuracy; the
speed threshold a model was trained with is applied wherever it is used; units are stored and checked; the
validation split is stored by trial id; decisions the rest check retracts are not counted as decisions."""

import copy
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary, ModelFormatError, demonstrations_from_trials
from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.evaluation.metrics import forced_accuracy, summarise
from dmp_recognition.evaluation.stress import resample_rate
from dmp_recognition.recognition.modes import make_recognizer
from dmp_recognition.recognition.recognizer import episode_bounds, recognize_trial
from dmp_recognition.recognition.rest_check import RestCheck

DATA = Path(__file__).parent / "data"
RECOMMENDED = {"horizon": 3, "integrator": "midpoint", "tempos": (0.75, 1.0, 1.33), "tempo_pooling": "shared"}


@pytest.fixture(scope="module")
def ft_model():
    return BehaviourLibrary.load(DATA / "model_reaching_ft")


def test_same_accuracy_at_30_60_100_and_120_hz(ft_model, reaching_set):
    """Half of the test trials resampled to each rate; the recommended mode gets the rate and nothing else."""
    trials = reaching_set.test[::2]
    forced = {}
    for rate in (30, 60, 100, 120):
        at_rate = trials if rate == 30 else [resample_rate(t, rate) for t in trials]
        assert np.median(np.diff(at_rate[0].t)) == pytest.approx(1 / rate)
        rec = make_recognizer(ft_model, "reanchored", threshold=math.inf, rate_hz=rate, **RECOMMENDED)
        forced[rate] = forced_accuracy(cmp.mode_records(rec, at_rate))
    for rate in (60, 100, 120):
        assert abs(forced[rate][1.0] - forced[30][1.0]) <= 0.03, (rate, forced[rate], forced[30])
        late = [f for f in forced[30] if f >= 0.5]
        mean = np.mean([forced[rate][f] for f in late])
        assert abs(mean - np.mean([forced[30][f] for f in late])) <= 0.03, (rate, forced[rate], forced[30])
    assert forced[30][1.0] >= 0.9


def test_validation_split_is_stored_by_trial_id(reaching_model, reaching_set):
    """The order of the trials given does not matter (it used to rebuild the split from the order)."""
    fit, val = cmp.validation_split(reaching_model, reaching_set.train)
    fit_r, val_r = cmp.validation_split(reaching_model, list(reversed(reaching_set.train)))
    assert len(val) == 36 and {t.trial_id for t in val_r} == {t.trial_id for t in val}
    assert not {t.trial_id for t in fit} & {t.trial_id for t in val}
    with pytest.raises(cmp.SplitError, match="not among the training trials"):
        cmp.validation_split(reaching_model, reaching_set.train[:50])
    legacy = copy.copy(reaching_model)
    legacy.training_report_ = {"behaviours": {b: {} for b in reaching_model.behaviours_}}
    with pytest.raises(cmp.SplitError, match="stores no validation split"):
        cmp.validation_split(legacy, reaching_set.train)


@pytest.mark.training
def test_training_stores_rate_units_and_split(reaching_set, tmp_path):
    train = [t for t in reaching_set.train if t.behaviour in ("R", "D")][:12]
    lib = BehaviourLibrary(max_epochs=20, val_fraction=0.25, progress=False).fit(demonstrations_from_trials(train))
    assert lib.rate_hz_ == pytest.approx(30.0) and lib.units == "m"
    ids = lib.validation_ids()
    assert ids and ids <= {t.trial_id for t in train}
    back = BehaviourLibrary.load(lib.save(tmp_path / "m"))
    assert back.rate_hz_ == pytest.approx(30.0) and back.units == "m" and back.validation_ids() == ids
    fast = [resample_rate(t, 60.0) for t in train]
    assert BehaviourLibrary(max_epochs=10, progress=False).fit(
        demonstrations_from_trials(fast)
    ).rate_hz_ == pytest.approx(60.0)


def test_units_are_checked_on_load(tmp_path):
    folder = tmp_path / "mm"
    shutil.copytree(DATA / "model_reaching", folder)
    meta = json.loads((folder / "metadata.json").read_text())
    meta["units"] = "mm"
    (folder / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError, match="units 'mm'"):
        BehaviourLibrary.load(folder)


def test_the_model_speed_threshold_trims_episodes(reaching_model, reaching_set, tmp_path):
    trial = reaching_set.test[0]
    slow = copy.copy(reaching_model)
    slow.speed_threshold = 0.12
    res = recognize_trial(make_recognizer(slow, "paper", threshold=math.inf), trial)
    assert (res.onset, res.stop) == episode_bounds(trial, 0.12) != episode_bounds(trial, 0.05)
    rc = RestCheck.fit(reaching_set.train, speed_threshold=0.12)
    rc05 = RestCheck.fit(reaching_set.train, speed_threshold=0.05)
    rc05.rest = rc.rest  # same rest points: only the trimming of the trial differs
    assert rc.statistic(trial) != rc05.statistic(trial)
    assert RestCheck.load(rc.save(tmp_path / "rc.json")).speed_threshold == 0.12


def test_retracted_decisions_are_not_counted(reaching_model, reaching_set):
    """A decision the rest check retracts at the end of the motion is no decision in the tables."""
    from dmp_recognition.recognition.rest_check import RestCheck

    fit, val = cmp.validation_split(reaching_model, reaching_set.train)
    check = RestCheck.fit(fit)
    check.calibrate(val)
    check.threshold = 1e-4  # every motion ends "rejected"
    rec = make_recognizer(reaching_model, "reanchored", horizon=3, threshold=math.inf, rest_check=check)
    records = cmp.mode_records(rec, reaching_set.test[:6])
    assert all(r.ended_rejected() for r in records)
    assert all(r.raw_decision(1.01)[0] is not None for r in records)  # decided during the motion ...
    s = summarise(records, 1.01)
    assert s["decided"] == 0 and s["accuracy"] == 0.0  # ... and retracted at its end


def test_evaluate_counts_retracted_decisions_as_none(reaching_model, reaching_set):
    """``evaluate`` (evaluate_trials) applies the rest check as the comparison and the node do."""
    from dmp_recognition.evaluation.reproduction import evaluate_trials
    from dmp_recognition.recognition.rest_check import RestCheck

    fit, val = cmp.validation_split(reaching_model, reaching_set.train)
    check = RestCheck.fit(fit)
    check.calibrate(val)
    trials = reaching_set.test[:6]

    def with_check(threshold):
        check.threshold = threshold

        def build(lb):
            return make_recognizer(lb, "reanchored", horizon=3, threshold=math.inf, rest_check=check)

        return summarise(evaluate_trials(reaching_model, trials, make_recognizer=build, progress=False), 1.01)

    assert with_check(1e6)["decided"] == len(trials)  # the check never fires (1,000 km): every trial decided
    retracted = with_check(1e-4)  # every motion ends "rejected"
    assert retracted["decided"] == 0 and retracted["accuracy"] == 0.0
