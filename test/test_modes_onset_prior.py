"""Onset prior: fitting recovers known start regions, files are checked, modes add exactly weight x cost."""

import json
import math

import numpy as np
import pytest

from dmp_recognition.datasets.trials import Trial
from dmp_recognition.recognition.modes import ModeError, make_recognizer
from dmp_recognition.recognition.onset_prior import OnsetPrior, OnsetPriorError, trial_onset
from dmp_recognition.recognition.recognizer import recognize_trial

OBJ = np.array([0.45, 0.17, 1.15])


def straight_trial(start, behaviour, k, rate=30.0):
    """Rest 0.5 s at ``start``, a 1 s minimum-jerk reach to the object, rest 0.5 s."""
    t = np.arange(0.0, 2.0, 1.0 / rate)
    s = np.clip((t - 0.5) / 1.0, 0.0, 1.0)
    u = 10 * s**3 - 15 * s**4 + 6 * s**5
    x = start[None, :] + (OBJ - start)[None, :] * u[:, None]
    return Trial(t=t, hand=x, objects={"LO": OBJ.copy()}, behaviour=behaviour, object="LO", trial_id=f"{behaviour}{k}")


def synthetic_trials(n=40, sd=0.02, seed=0):
    rng = np.random.default_rng(seed)
    centres = {"A": OBJ + np.array([-0.3, -0.3, -0.2]), "B": OBJ + np.array([-0.3, 0.2, -0.2])}
    trials = [straight_trial(centres[b] + rng.normal(0, sd, 3), b, k) for b in centres for k in range(n)]
    return trials, centres


def test_fit_recovers_start_regions():
    trials, centres = synthetic_trials(n=200, sd=0.02)
    prior = OnsetPrior.fit(trials)
    assert prior.behaviours == ["A", "B"] and prior.counts == [200, 200]
    # the onset (speed first above 0.05 m/s) is ~1 mm along these 1 s reaches: the means are the start centres
    for i, b in enumerate("AB"):
        assert np.allclose(prior.mean[i], centres[b] - OBJ, atol=0.01)
    assert np.allclose(prior.sigma, 0.02, rtol=0.2)
    # an onset in A's region costs A less than B
    cost = prior.cost(centres["A"], OBJ[None, :], ["A", "B"], [0, 0])
    assert cost[0] < 1.0 < 10.0 < cost[1]


def test_fit_errors():
    trials, _ = synthetic_trials(n=3)
    with pytest.raises(OnsetPriorError, match="no training trial of behaviour"):
        OnsetPrior.fit(trials, behaviours=["A", "B", "C"])


def test_file_roundtrip_and_corrupt_files(tmp_path):
    trials, _ = synthetic_trials(n=10)
    prior = OnsetPrior.fit(trials)
    p = prior.save(tmp_path / "prior.json")
    back = OnsetPrior.load(p)
    assert back.behaviours == prior.behaviours
    assert np.allclose(back.mean, prior.mean) and np.allclose(back.sigma, prior.sigma)
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(OnsetPriorError, match="not valid JSON"):
        OnsetPrior.load(tmp_path / "bad.json")
    with pytest.raises(OnsetPriorError, match="does not exist"):
        OnsetPrior.load(tmp_path / "missing.json")
    d = json.loads(p.read_text())
    d["sigma_m"][0] = -1.0
    (tmp_path / "neg.json").write_text(json.dumps(d))
    with pytest.raises(OnsetPriorError, match="positive"):
        OnsetPrior.load(tmp_path / "neg.json")
    d = json.loads(p.read_text())
    d["format"] = "something else"
    (tmp_path / "fmt.json").write_text(json.dumps(d))
    with pytest.raises(OnsetPriorError, match="is not a"):
        OnsetPrior.load(tmp_path / "fmt.json")


def reaching_prior(reaching_model, reaching_set):
    return OnsetPrior.fit(reaching_set.train, behaviours=reaching_model.behaviours_)


def test_mode_adds_weight_times_cost_exactly(reaching_model, reaching_set, tmp_path):
    prior = reaching_prior(reaching_model, reaching_set)
    path = prior.save(tmp_path / "prior.json")
    trial = reaching_set.test[0]
    plain = recognize_trial(make_recognizer(reaching_model, "reanchored", horizon=3, threshold=math.inf), trial)
    with_prior = recognize_trial(
        make_recognizer(
            reaching_model, "reanchored", horizon=3, threshold=math.inf, onset_prior=str(path), onset_prior_weight=0.5
        ),
        trial,
    )
    x0, k = trial_onset(trial)
    names = list(dict.fromkeys(o for _, o in plain.labels))
    goals = np.array([trial.object_position(o, k) for o in names])
    cost = prior.cost(x0, goals, [b for b, _ in plain.labels], [names.index(o) for _, o in plain.labels])
    assert np.all(cost > 0)
    assert np.allclose(with_prior.errors, plain.errors + 0.5 * cost[None, :], rtol=0, atol=1e-9)
    off = recognize_trial(
        make_recognizer(
            reaching_model, "reanchored", horizon=3, threshold=math.inf, onset_prior=prior, onset_prior_weight=0.0
        ),
        trial,
    )
    assert np.array_equal(off.errors, plain.errors)


def test_prior_decides_between_start_regions(reaching_model, reaching_set):
    """A prior that puts behaviour R's start exactly at the onset makes R win at once; without it, R does not."""
    prior = reaching_prior(reaching_model, reaching_set)
    trial = next(t for t in reaching_set.test if t.label == ("D", "LO"))
    x0, k = trial_onset(trial)
    prior.mean[:] = prior.mean + 1.0  # every behaviour starts 1 m away from here ...
    prior.mean[prior.behaviours.index("R")] = x0 - trial.object_position("LO", k)  # ... but R, relative to LO
    rec = make_recognizer(reaching_model, "reanchored", horizon=3, threshold=1.5, onset_prior=prior)
    res = recognize_trial(rec, trial)
    assert res.labels[int(np.argmin(res.errors[0]))] == ("R", "LO")
    assert res.decision is not None and (res.decision.behaviour, res.decision.object) == ("R", "LO")
    assert res.decision.frame <= 2


def test_mode_parameter_errors(reaching_model, reaching_set):
    prior = reaching_prior(reaching_model, reaching_set)
    with pytest.raises(ModeError, match="onset_prior_weight"):
        make_recognizer(reaching_model, "reanchored", onset_prior=prior, onset_prior_weight=-1)
    with pytest.raises(ModeError, match="onset_prior_weight"):
        make_recognizer(reaching_model, "reanchored", onset_prior=prior, onset_prior_weight="heavy")
    with pytest.raises(ModeError, match="no parameter"):
        make_recognizer(reaching_model, "paper", onset_prior=prior)
    partial = OnsetPrior(behaviours=["R"], mean=prior.mean[:1], sigma=prior.sigma)
    with pytest.raises(OnsetPriorError, match="no behaviour"):
        make_recognizer(reaching_model, "reanchored", onset_prior=partial)
    with pytest.raises(OnsetPriorError, match="must be an OnsetPrior"):
        make_recognizer(reaching_model, "reanchored", onset_prior=42)
