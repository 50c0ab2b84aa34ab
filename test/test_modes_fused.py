"""Mode ``fused``: the generative scores plus a weighted nearest-demonstration prefix score. At weight 0 it is the
re-anchored mode exactly; it is linear in the weight (the offline weight choice is the online result); a
demonstration scores zero against itself; the weight is chosen on validation; bad templates are one-line errors."""

import json

import numpy as np
import pytest

from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition import fusion as fu
from dmp_recognition.recognition.modes import ModeError, make_recognizer
from dmp_recognition.recognition.recognizer import recognize_trial

DYNAMICS = {"horizon": 3, "integrator": "midpoint", "tempos": (0.75, 1.0, 1.33), "tempo_pooling": "shared"}


@pytest.fixture(scope="module")
def templates(reaching_model, reaching_set):
    fit, _ = cmp.validation_split(reaching_model, reaching_set.train)
    return fu.PrefixTemplates.fit(fit, reaching_model.behaviours_, rate_hz=reaching_set.rate_hz)


def test_weight_zero_is_the_reanchored_mode(reaching_model, reaching_set, templates):
    trial = reaching_set.test[0]
    ref = recognize_trial(make_recognizer(reaching_model, "reanchored", threshold=np.inf, **DYNAMICS), trial)
    got = recognize_trial(
        make_recognizer(reaching_model, "fused", templates=templates, prefix_weight=0.0, threshold=np.inf), trial
    )
    assert np.array_equal(ref.errors, got.errors)


def test_linear_in_the_weight(reaching_model, reaching_set, templates):
    trials = reaching_set.test[:4]

    def recs(w):
        return cmp.mode_records(
            make_recognizer(reaching_model, "fused", templates=templates, prefix_weight=w, threshold=np.inf), trials
        )

    r0, r1, r5 = recs(0.0), recs(1.0), recs(5.0)
    comps = fu.prefix_components(r0, r1)
    assert all(np.all(c >= -1e-12) for c in comps) and any(c[-1].max() > 0 for c in comps)
    for a, b in zip(fu.with_prefix_weight(r0, comps, 5.0), r5):
        assert np.allclose(a.errors, b.errors, rtol=1e-9, atol=1e-12)


def test_a_demonstration_matches_itself(reaching_model, reaching_set):
    trial = next(t for t in reaching_set.train if t.behaviour == "L")
    others = [t for b in ("R", "D") for t in [t for t in reaching_set.train if t.behaviour == b][:5]]
    tpl = fu.PrefixTemplates.fit([trial] + others, reaching_model.behaviours_, rate_hz=reaching_set.rate_hz)
    rec = make_recognizer(reaching_model, "fused", templates=tpl, prefix_weight=1.0, threshold=np.inf)
    recognize_trial(rec, trial)
    scores = rec.prefix_scores()
    own = rec.labels.index(tuple(trial.label))
    assert scores[own] < 1e-9
    assert np.delete(scores, own).min() > 1e-3  # m^2: every other hypothesis is far from its templates


def test_weight_chosen_on_validation(reaching_model, reaching_set, templates):
    _, val = cmp.validation_split(reaching_model, reaching_set.train)
    val = val[::3]

    def recs(w):
        return cmp.mode_records(
            make_recognizer(reaching_model, "fused", templates=templates, prefix_weight=w, threshold=np.inf), val
        )

    w, rows = fu.choose_prefix_weight(recs(0.0), recs(1.0), weights=(0.0, 1.0, 10.0))
    assert [r["weight"] for r in rows] == [0.0, 1.0, 10.0]
    assert w == max(rows, key=lambda r: (r["validation_hm"], r["validation_forced_100"]))["weight"]


def test_templates_round_trip_and_bad_files(tmp_path, templates, reaching_model):
    path = templates.save(tmp_path / "templates.json")
    back = fu.PrefixTemplates.load(path)
    assert back.behaviours == templates.behaviours and back.rate_hz == templates.rate_hz
    assert np.allclose(back.motions["R"][0], templates.motions["R"][0], atol=1e-5)
    d = json.loads(path.read_text())
    d["motions_m"]["R"][0][3][1] = float("nan")
    (tmp_path / "nan.json").write_text(json.dumps(d))
    with pytest.raises(fu.PrefixTemplatesError, match="finite"):
        fu.PrefixTemplates.load(tmp_path / "nan.json")
    d = json.loads(path.read_text())
    del d["motions_m"]["L"]
    (tmp_path / "missing.json").write_text(json.dumps(d))
    with pytest.raises(fu.PrefixTemplatesError, match="missing or invalid field"):
        fu.PrefixTemplates.load(tmp_path / "missing.json")
    with pytest.raises(ModeError, match="needs `templates`"):
        make_recognizer(reaching_model, "fused")
    with pytest.raises(ModeError, match="prefix_weight"):
        make_recognizer(reaching_model, "fused", templates=templates, prefix_weight=-1.0)
    partial = fu.PrefixTemplates(behaviours=["R"], motions={"R": templates.motions["R"]})
    with pytest.raises(ModeError, match="no behaviour"):
        make_recognizer(reaching_model, "fused", templates=partial)


def test_prefix_score_is_continuous_in_time(reaching_model, reaching_set, templates):
    """Timestamps that differ in their last digits (a trial written to CSV and read back is rounded to 1e-8 s) give
    the same scores and decisions: the templates are interpolated between frames, not looked up at the nearest one
    (at tempo 0.75 every fourth frame falls half-way between two template frames)."""
    import copy

    rng = np.random.default_rng(11)
    decisions = []
    for trial in reaching_set.test[:6]:
        jittered = copy.copy(trial)
        jittered.t = trial.t + rng.uniform(-1e-8, 1e-8, trial.t.shape)

        def run(tr):
            rec = make_recognizer(
                reaching_model, "fused", templates=templates, prefix_weight=30.0, threshold=1.05, **DYNAMICS
            )
            return recognize_trial(rec, tr)

        a, b = run(trial), run(jittered)
        assert a.errors.shape == b.errors.shape
        assert np.allclose(a.errors, b.errors, rtol=1e-5, atol=1e-9), trial.trial_id  # velocity from t: ~1e-6

        def decided(r):
            return None if r.decision is None else (r.decision.behaviour, r.decision.object, r.decision.frame)

        assert decided(a) == decided(b), trial.trial_id
        decisions.append(decided(a))
    assert sum(d is not None for d in decisions) >= 3  # the comparison covers decisions, not only scores


def test_templates_are_interpolated_between_frames(reaching_model):
    """The prefix score compares frame k with the template at s * k template frames, linearly interpolated: a
    straight template at 0.1 m per frame seen at half its speed is matched exactly at every frame."""
    names = list(reaching_model.behaviours_)
    line = np.zeros((20, 3))
    line[:, 0] = -0.1 * np.arange(19, -1, -1)  # object-centred, ends at the object
    tpl = fu.PrefixTemplates(behaviours=names, motions={b: [line] for b in names}, rate_hz=30.0)
    rec = make_recognizer(
        reaching_model, "fused", templates=tpl, prefix_weight=1.0, prefix_tempos=(0.5,), threshold=np.inf
    )
    goal = np.array([0.4, 0.0, 1.1])
    start = goal + line[0]
    rec.start(0.0, start, {"obj": goal}, np.array([1.5, 0.0, 0.0]))
    for k in range(1, 12):
        rec.update(k / 30.0, start + np.array([0.05 * k, 0.0, 0.0]))
    assert np.all(rec.prefix_scores() < 1e-20)
    rec.update(12 / 30.0, start + np.array([0.05 * 12 + 0.01, 0.0, 0.0]))  # 1 cm off the half-speed line
    assert np.allclose(rec.prefix_scores(), 1e-4, rtol=1e-6)


def test_many_hypotheses_path_equals_the_few_hypotheses_path(reaching_model, templates, monkeypatch):
    rng = np.random.default_rng(3)
    objects = {f"o{k}": np.array([0.45, 0.0, 1.15]) + rng.normal(0, 0.1, 3) for k in range(30)}  # 90 hypotheses
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])

    def scores():
        rec = make_recognizer(reaching_model, "fused", templates=templates, prefix_weight=1.0, threshold=np.inf)
        rec.start(0.0, x0, objects, v0)
        for k in range(1, 40):
            rec.update(k / 30.0, x0 + v0 * k / 30.0)
        return rec.prefix_scores()

    many = scores()
    monkeypatch.setattr(fu, "SMALL_HYPOTHESES", 1000)
    few = scores()
    assert many.shape == (90,) and np.allclose(many, few, rtol=1e-9, atol=1e-12)


def test_prefix_score_is_the_same_at_other_rates(reaching_model, reaching_set, templates):
    """The same trial resampled to 60 and 120 Hz: the prefix score of every hypothesis (templates at 30 Hz) stays
    the sum it is at 30 Hz within 5 % or 0.01 m^2 (frames scaled by template rate / stream rate, templates indexed
    by time), and the nearest hypothesis is the same."""
    from dmp_recognition.evaluation.stress import resample_rate

    trial = reaching_set.test[2]
    scores = {}
    for rate in (30, 60, 120):
        at_rate = trial if rate == 30 else resample_rate(trial, rate)
        rec = make_recognizer(
            reaching_model, "fused", templates=templates, prefix_weight=1.0, threshold=np.inf, rate_hz=rate
        )
        recognize_trial(rec, at_rate)
        scores[rate] = rec.prefix_scores()
    for rate in (60, 120):
        assert np.allclose(scores[rate], scores[30], rtol=0.05, atol=0.01), (rate, scores[rate], scores[30])
        assert np.argmin(scores[rate]) == np.argmin(scores[30])


def test_calibrate_fused_uses_the_validation_split_only(reaching_model, reaching_set):
    train = reaching_set.train
    out = fu.calibrate_fused(reaching_model, train, reaching_set.rate_hz)
    assert out["prefix_weight"] > 0 and out["threshold"] > 1
    assert out["report"]["validation_trials"] == len(cmp.validation_split(reaching_model, train)[1])
    assert sum(len(v) for v in out["templates"].motions.values()) == len(train)  # deployed: every training trial
    rec = make_recognizer(reaching_model, "fused", **out["parameters"])
    assert rec.prefix_weight == out["prefix_weight"]
