"""Mode ``fused_reject``: the online fit statistic is the offline ratio m / c(k); with one behaviour left out its
trials score higher than the known ones and a threshold from known validation trials rejects some of them before
any decision, while the online decisions equal the offline ones; curve files are checked."""

import json
import math

import numpy as np
import pytest

from dmp_recognition.evaluation import comparison as cmp
from dmp_recognition.recognition import cumulative_reject as cr
from dmp_recognition.recognition import fusion as fu
from dmp_recognition.recognition.modes import ModeError, make_recognizer

LEFT_OUT = "L"


@pytest.fixture(scope="module")
def setup(reaching_model, reaching_set):
    fit, val = cmp.validation_split(reaching_model, reaching_set.train)
    known_b = [b for b in reaching_model.behaviours_ if b != LEFT_OUT]
    sub = cmp.library_subset(reaching_model, known_b)
    tpl = fu.PrefixTemplates.fit([t for t in fit if t.behaviour != LEFT_OUT], known_b)
    kval = [t for t in val if t.behaviour != LEFT_OUT]

    def recs(w, trials):
        return cmp.mode_records(make_recognizer(sub, "fused", templates=tpl, prefix_weight=w, threshold=np.inf), trials)

    v0, v1 = recs(0.0, kval), recs(1.0, kval)
    lw = fu.likelihood_weight(v0, v1, 3, sub.dim_)
    rv = fu.with_prefix_weight(v0, fu.prefix_components(v0, v1), lw["weight"])
    curve = cr.fit_curve(rv, lw["residual_mean_m"], 30.0)
    curve.reject_threshold = cmp.reject_threshold_from(cr.with_ratio(rv, curve))
    test = [t for t in reaching_set.test if t.behaviour == LEFT_OUT][:8] + [
        t for t in reaching_set.test if t.behaviour != LEFT_OUT
    ][:8]
    return sub, tpl, lw, curve, test, rv


def fused_reject(sub, tpl, lw, curve, **kwargs):
    """Mode fused_reject on the known library at the likelihood weight, with ``curve``."""
    return make_recognizer(sub, "fused_reject", templates=tpl, prefix_weight=lw["weight"], reject_curve=curve, **kwargs)


def test_curve_is_near_the_known_level(setup):
    _, _, _, curve, _, rv = setup
    assert np.all(curve.values > 0)
    # known motions: about leads (3) + dim / 2 (1.5) nats per frame once the motion is under way
    assert 1.0 < np.median(curve.values[5:30]) < 15.0
    assert 1.0 < curve.reject_threshold < 10.0


def test_online_equals_offline_and_unknown_scores_higher(setup):
    sub, tpl, lw, curve, test, _ = setup
    rec = fused_reject(sub, tpl, lw, curve, threshold=1.05)
    online = cmp.mode_records(rec, test)
    plain = cmp.mode_records(
        make_recognizer(sub, "fused", templates=tpl, prefix_weight=lw["weight"], threshold=np.inf), test
    )
    offline = cr.with_ratio(plain, curve, reject_threshold=curve.reject_threshold)
    for on, off in zip(online, offline):
        ok = on.observed & np.isfinite(off.fit)
        assert np.allclose(on.fit[ok], off.fit[ok], rtol=1e-9)
        assert np.all(np.isnan(on.fit[np.isnan(off.fit) & on.observed]))
    # the online recognizer stops deciding once rejected: compare its decisions with the offline rule
    for r_off, tr in zip(offline, test):
        res_rec = fused_reject(sub, tpl, lw, curve, threshold=1.05)
        from dmp_recognition.recognition.recognizer import recognize_trial

        res = recognize_trial(res_rec, tr)
        label, frame = r_off.raw_decision(1.05)
        if label is None:
            assert res.decision is None
        else:
            assert res.decision is not None and (res.decision.behaviour, res.decision.object) == tuple(label)
        assert res.rejected == (r_off.rejection_frame() is not None and (frame is None))
    unknown = [np.nanmax(r.fit) for r, t in zip(offline, test) if t.behaviour == LEFT_OUT]
    known = [np.nanmax(r.fit) for r, t in zip(offline, test) if t.behaviour != LEFT_OUT]
    assert np.median(unknown) > np.median(known)


def test_hold_delays_decisions_online_as_offline(setup):
    """With ``hold_threshold`` no decision is taken at a frame whose ratio is above it: online decisions equal the
    offline rule's (ModeRecord.hold_threshold), and on the left-out behaviour's trials the hold changes some."""
    from dmp_recognition.recognition.recognizer import recognize_trial

    sub, tpl, lw, curve, test, rv = setup
    hold = cmp.reject_threshold_from(cr.with_ratio(rv, curve), margin=1.0)
    assert hold < curve.reject_threshold
    plain = cmp.mode_records(
        make_recognizer(sub, "fused", templates=tpl, prefix_weight=lw["weight"], threshold=np.inf), test
    )
    held = cr.with_ratio(plain, curve, reject_threshold=curve.reject_threshold, hold_threshold=hold)
    free = cr.with_ratio(plain, curve, reject_threshold=curve.reject_threshold)
    changed = 0
    for r_held, r_free, tr in zip(held, free, test):
        rec = fused_reject(sub, tpl, lw, curve, hold_threshold=hold, threshold=1.05)
        res = recognize_trial(rec, tr)
        label, frame = r_held.raw_decision(1.05)
        if label is None:
            assert res.decision is None, tr.trial_id
        else:
            assert res.decision is not None and (res.decision.behaviour, res.decision.object) == tuple(label)
            assert r_held.fit[frame] <= hold
        changed += r_free.raw_decision(1.05) != (label, frame)
    assert changed >= 1
    with pytest.raises(ModeError, match="hold_threshold"):
        make_recognizer(
            sub, "fused_reject", templates=tpl, reject_curve=curve, hold_threshold=2 * curve.reject_threshold
        )
    with pytest.raises(ModeError, match="hold_threshold"):
        make_recognizer(sub, "fused_reject", templates=tpl, reject_curve=curve, hold_threshold=float("nan"))


def test_curve_files_and_errors(tmp_path, setup):
    sub, tpl, lw, curve, _, _ = setup
    path = curve.save(tmp_path / "curve.json")
    back = cr.RejectCurve.load(path)
    assert np.allclose(back.values, curve.values) and back.reject_threshold == curve.reject_threshold
    d = json.loads(path.read_text())
    d["values_nats"][2] = -1.0
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(cr.RejectCurveError, match="positive finite"):
        cr.RejectCurve.load(tmp_path / "bad.json")
    uncalibrated = cr.RejectCurve(values=curve.values, rate_hz=30.0, residual_mean_m=lw["residual_mean_m"])
    with pytest.raises(ModeError, match="reject_threshold"):
        make_recognizer(sub, "fused_reject", templates=tpl, reject_curve=uncalibrated)
    with pytest.raises(ModeError, match="reject_curve"):
        make_recognizer(sub, "fused_reject", templates=tpl)
    assert math.isfinite(cr.as_curve(str(path)).reject_threshold)


def test_curve_between_frames_and_timestamp_jitter(setup):
    """At a stream rate that is not the curve's (60 Hz against 30 Hz) every other frame falls half-way between two
    curve frames: c is interpolated there (not rounded half to even), so timestamps that differ in their last
    digits give the same fit statistic and the online statistic still equals the offline one."""
    import copy

    from dmp_recognition.evaluation.stress import resample_rate

    c = cr.RejectCurve(values=np.array([1.0, 3.0, 5.0]), rate_hz=30.0, residual_mean_m=0.01)
    assert np.allclose(c.at([-1.0, 0.0, 0.5, 1.5, 2.0, 7.0]), [1.0, 1.0, 2.0, 4.0, 5.0, 5.0])
    assert np.array_equal(cr.model_frames(np.array([1 / 60, 2 / 60 + 1e-12, 0.1 - 1e-12]), 30.0), [0.5, 1.0, 3.0])
    sub, tpl, lw, curve, test, _ = setup
    rng = np.random.default_rng(5)
    for trial in test[:4]:
        fast = resample_rate(trial, 60.0)
        jittered = copy.copy(fast)
        jittered.t = fast.t + rng.uniform(-1e-8, 1e-8, fast.t.shape)

        def fits(tr):
            rec = fused_reject(sub, tpl, lw, curve, threshold=np.inf, rate_hz=60.0)
            return cmp.mode_records(rec, [tr])[0].fit

        a, b = fits(fast), fits(jittered)
        ok = np.isfinite(a)
        assert ok.sum() > 20 and np.array_equal(ok, np.isfinite(b))
        assert np.allclose(a[ok], b[ok], rtol=1e-5), trial.trial_id
