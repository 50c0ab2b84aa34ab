"""Rest check: rest points are recovered, the threshold comes from known trials, an unknown behaviour's motion
ends rejected (also after a decision, online and in the episode runner) while known ones pass; files are checked."""

import json
import math

import numpy as np
import pytest

from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition.episodes import EpisodeRunner
from dmp_recognition.recognition.modes import make_recognizer
from dmp_recognition.recognition.recognizer import recognize_trial
from dmp_recognition.recognition.rest_check import RestCheck, RestCheckError, trial_rest

LEFT_OUT = "L"


@pytest.fixture(scope="module")
def split(reaching_model, reaching_set):
    fit, val = cmp.validation_split(reaching_model, reaching_set.train)
    known = [b for b in reaching_model.behaviours_ if b != LEFT_OUT]
    sub = cmp.library_subset(reaching_model, known)
    check = RestCheck.fit(fit, behaviours=known)
    check.calibrate([t for t in val if t.behaviour != LEFT_OUT])
    return sub, check


def test_rest_points_are_recovered(reaching_set):
    """The generator ends R / D / L 7 cm beside / in front of / beside the object (end_offset, 1 cm spread)."""
    check = RestCheck.fit(reaching_set.train)
    assert check.behaviours == ["D", "L", "R"]
    expected = {"R": (-0.01, -0.07, 0.0), "D": (-0.07, 0.0, 0.0), "L": (-0.01, 0.07, 0.0)}
    for b, e in expected.items():
        assert np.allclose(check.rest[check.behaviours.index(b)], e, atol=0.015), b
    assert math.isinf(check.threshold)


def test_threshold_from_known_trials(split, reaching_set):
    _, check = split
    known = [t for t in reaching_set.test if t.behaviour != LEFT_OUT]
    unknown = [t for t in reaching_set.test if t.behaviour == LEFT_OUT]
    stats_known = [check.statistic(t) for t in known]
    stats_unknown = [check.statistic(t) for t in unknown]
    assert 0.01 < check.threshold < 0.06  # metres: largest known held-out statistic + 1 cm
    assert np.mean(np.array(stats_known) > check.threshold) <= 0.05
    assert np.mean(np.array(stats_unknown) > check.threshold) >= 0.9


def test_unknown_motion_ends_rejected_online(split, reaching_set):
    sub, check = split
    unknown = next(t for t in reaching_set.test if t.behaviour == LEFT_OUT and check.statistic(t) > check.threshold)
    known = next(t for t in reaching_set.test if t.behaviour != LEFT_OUT)
    rec = make_recognizer(sub, "reanchored", horizon=3, threshold=1.023, rest_check=check)
    res = recognize_trial(rec, unknown)
    assert res.rejected and res.rest_misfit > check.threshold
    assert res.decision is not None  # decided early on the look-alike known behaviour, then retracted at the end
    res_known = recognize_trial(make_recognizer(sub, "reanchored", horizon=3, threshold=1.023, rest_check=check), known)
    assert not res_known.rejected and res_known.rest_misfit <= check.threshold
    # without the check nothing is rejected and the scores are the same
    plain = recognize_trial(make_recognizer(sub, "reanchored", horizon=3, threshold=1.023), unknown)
    assert not plain.rejected and math.isnan(plain.rest_misfit)
    assert np.array_equal(plain.errors, res.errors)


def test_finish_reports_the_misfit_of_the_rest_position(split, reaching_set):
    sub, check = split
    trial = next(t for t in reaching_set.test if t.behaviour != LEFT_OUT)
    rec = make_recognizer(sub, "reanchored", horizon=3, threshold=math.inf, rest_check=check)
    x0 = trial.hand[40]
    rec.start(trial.t[40], x0, trial.objects, np.zeros(3))
    far = x0 + np.array([0.0, 0.0, 0.5])
    st = rec.finish(trial.t[41], far)
    assert st.rejected and st.reject_reason == "rest" and st.rest_misfit > 0.4
    rec.stop()
    rec.start(trial.t[40], x0, trial.objects, np.zeros(3))
    x_rest, _ = trial_rest(trial)
    st = rec.finish(trial.t[41], np.full(3, np.nan))  # NaN: the last observed frame (the onset here) is used
    assert not math.isnan(st.rest_misfit)
    with pytest.raises(ValueError, match="shape"):
        rec.finish(trial.t[41], np.zeros(2))
    rec.stop()
    with pytest.raises(RuntimeError, match="start"):
        rec.finish(0.0)


def test_episode_runner_reports_the_rejection_when_the_motion_ends(split, reaching_set):
    sub, check = split
    trial = next(t for t in reaching_set.test if t.behaviour == LEFT_OUT and check.statistic(t) > check.threshold)
    runner = EpisodeRunner(make_recognizer(sub, "reanchored", horizon=3, threshold=1.023, rest_check=check))
    ups = [runner.push(t, x, trial.objects) for t, x in zip(trial.t, trial.hand)]
    ended = [u for u in ups if u.final_state is not None]
    assert len(ended) == 1 and ended[0].ended_rejected and ended[0].final_state.reject_reason == "rest"
    assert sum(u.new_decision is not None for u in ups) == 1  # the decision came first, the rejection at the end


def test_paper_mode_has_no_end_check(reaching_model, reaching_set):
    res = recognize_trial(make_recognizer(reaching_model, "paper"), reaching_set.test[0])
    assert not res.rejected and math.isnan(res.rest_misfit)


def test_files_and_errors(split, tmp_path, reaching_model):
    _, check = split
    back = RestCheck.load(check.save(tmp_path / "rest.json"))
    assert back.behaviours == check.behaviours and back.threshold == pytest.approx(check.threshold)
    assert np.allclose(back.rest, check.rest)
    d = json.loads((tmp_path / "rest.json").read_text())
    d["threshold_m"] = -0.1
    (tmp_path / "neg.json").write_text(json.dumps(d))
    with pytest.raises(RestCheckError, match="positive"):
        RestCheck.load(tmp_path / "neg.json")
    (tmp_path / "bad.json").write_text("[1, 2")
    with pytest.raises(RestCheckError, match="not valid JSON"):
        RestCheck.load(tmp_path / "bad.json")
    # the check must cover the library and carry a threshold
    with pytest.raises(RestCheckError, match="no behaviour"):
        make_recognizer(reaching_model, "reanchored", rest_check=check)  # L is missing from the check
    uncalibrated = RestCheck(behaviours=list(reaching_model.behaviours_), rest=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="no threshold"):
        make_recognizer(reaching_model, "reanchored", rest_check=uncalibrated)
    with pytest.raises(RestCheckError, match="calibrate needs"):
        uncalibrated.calibrate([])
