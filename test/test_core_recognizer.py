"""Online recognizer: eq. (6), eq. (7), the Upsilon rule, streaming vs batch, occlusions and frame order."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmp_recognition.recognition import (
    FrameOrderError,
    OnlineRecognizer,
    RecognizerInputError,
    first_decision_frame,
    recognition_signals,
    recognize_trial,
    upsilon_rule,
)
from dmp_recognition.recognition.signals import log_ratio

OBJECTS = {"LO": np.array([0.45, 0.17, 1.15]), "RO": np.array([0.45, -0.17, 1.15])}


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 50, allow_nan=False), min_size=2, max_size=12), st.floats(1.0001, 100))
def test_upsilon_rule_is_the_error_gap_rule(errors, threshold):
    e = np.array(errors)
    s = recognition_signals(e)
    top = np.sort(s)[::-1]
    gap = np.sort(e)[1] - np.sort(e)[0]
    assert upsilon_rule(e, threshold) == (gap > math.log(threshold))
    if top[1] > 1e-300 and abs(gap - math.log(threshold)) > 1e-9:
        assert upsilon_rule(e, threshold) == (top[0] / top[1] > threshold)


def test_signals_are_finite_for_huge_errors():
    s = recognition_signals(np.array([1e6, 1e6 + 1, 2e6, 1e9, 1e6 + 0.5, 3e6]))
    assert np.all(np.isfinite(s)) and s.sum() == pytest.approx(1.0)
    assert s[0] == pytest.approx(1 / (1 + math.exp(-1) + math.exp(-0.5)))


def test_signals_start_uniform(reaching_model):
    rec = OnlineRecognizer(reaching_model)
    st0 = rec.start(0.0, np.array([0.1, -0.25, 0.95]), OBJECTS, np.array([0.1, 0.0, 0.05]))
    np.testing.assert_allclose(st0.signals, np.full(6, 1 / 6))
    assert st0.labels == [(b, o) for b in ("R", "D", "L") for o in ("LO", "RO")]


@pytest.mark.parametrize("behaviour,obj", [("R", "LO"), ("D", "RO"), ("L", "LO")])
def test_a_perfect_match_wins(reaching_model, behaviour, obj):
    x0, v0 = np.array([0.1, -0.25, 0.95]), np.array([0.15, 0.05, 0.05])
    goals = np.vstack(list(OBJECTS.values()))
    sim = reaching_model.simulate(x0, v0, goals, 40, 1 / 30)
    path = sim[:, reaching_model.behaviour_index(behaviour), list(OBJECTS).index(obj)]
    rec = OnlineRecognizer(reaching_model, threshold=1.9)
    state = rec.start(0.0, x0, OBJECTS, v0)
    for k in range(1, 41):
        state = rec.update(k / 30, path[k])
    assert state.decision is not None
    assert (state.decision.behaviour, state.decision.object) == (behaviour, obj)
    assert state.errors[state.labels.index((behaviour, obj))] < 1e-9


def test_errors_are_summed_euclidean_distances(reaching_model):
    x0, v0 = np.array([0.1, -0.25, 0.95]), np.zeros(3)
    goals = np.vstack(list(OBJECTS.values()))
    sim = reaching_model.simulate(x0, v0, goals, 5, 1 / 30).reshape(6, 6, 3)
    obs = sim[:, 0] + np.array([0.01, 0.0, 0.0])  # observed = hypothesis 0 shifted by 1 cm
    obs[0] = x0
    rec = OnlineRecognizer(reaching_model, threshold=math.inf)
    rec.start(0.0, x0, OBJECTS, v0)
    for k in range(1, 6):
        state = rec.update(k / 30, obs[k])
    expected = np.linalg.norm(sim[1:6] - obs[1:6, None], axis=2).sum(0)
    np.testing.assert_allclose(state.errors, expected, atol=1e-12)
    assert state.errors[0] == pytest.approx(0.05)


def test_occluded_frames_are_skipped_without_corrupting_errors(reaching_model, reaching_set):
    tr = reaching_set.test[0]
    full = recognize_trial(OnlineRecognizer(reaching_model, math.inf), tr)
    holed = type(tr)(
        t=tr.t, hand=tr.hand.copy(), objects=tr.objects, behaviour=tr.behaviour, object=tr.object, trial_id="holed"
    )
    k = full.onset + 10
    holed.hand[k] = np.nan
    res = recognize_trial(OnlineRecognizer(reaching_model, math.inf), holed)
    # identical up to the hole, held over the hole, then lower by exactly the skipped frame's increment
    np.testing.assert_allclose(res.errors[:10], full.errors[:10])
    np.testing.assert_allclose(res.errors[10], res.errors[9])
    inc = full.errors[10] - full.errors[9]
    np.testing.assert_allclose(res.errors[-1], full.errors[-1] - inc, atol=1e-9)
    assert not res.observed[10] and np.all(np.isfinite(res.errors))


def test_older_frames_are_rejected_and_repeats_ignored(reaching_model):
    rec = OnlineRecognizer(reaching_model)
    rec.start(0.0, np.array([0.1, -0.25, 0.95]), OBJECTS, np.zeros(3))
    s1 = rec.update(0.1, np.array([0.12, -0.25, 0.96]))
    s2 = rec.update(0.1, np.array([0.3, -0.25, 0.96]))
    np.testing.assert_array_equal(s1.errors, s2.errors)
    assert s2.skipped == 1
    with pytest.raises(FrameOrderError, match="older than the previous frame"):
        rec.update(0.05, np.array([0.12, -0.25, 0.96]))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(objects={"LO": [np.nan, 0, 1]}), "NaN"),
        (dict(objects={"LO": [0, 1]}), "shape"),
        (dict(objects={}), "at least one object"),
        (dict(x0=[0, 1]), "shape"),
        (dict(x0=[np.nan, 0, 1]), "finite"),
    ],
)
def test_bad_start_input_is_reported(reaching_model, kwargs, match):
    rec = OnlineRecognizer(reaching_model)
    x0 = np.asarray(kwargs.get("x0", [0.1, -0.25, 0.95]), dtype=float)
    with pytest.raises(RecognizerInputError, match=match):
        rec.start(0.0, x0, kwargs.get("objects", OBJECTS), np.zeros(3))


def test_bad_update_input_and_unknown_behaviour(reaching_model):
    rec = OnlineRecognizer(reaching_model)
    with pytest.raises(RuntimeError, match="start"):
        rec.update(0.0, np.zeros(3))
    rec.start(0.0, np.array([0.1, -0.25, 0.95]), OBJECTS, np.zeros(3))
    with pytest.raises(RecognizerInputError, match="shape"):
        rec.update(0.1, np.zeros(2))
    with pytest.raises(KeyError, match="unknown behaviour 'X'"):
        reaching_model.behaviour_index("X")
    with pytest.raises(RecognizerInputError, match="threshold"):
        OnlineRecognizer(reaching_model, threshold=0.5)


def test_streaming_decision_equals_offline_rule(reaching_model, reaching_set):
    for tr in reaching_set.test[:12]:
        online = recognize_trial(OnlineRecognizer(reaching_model, threshold=1.9), tr)
        offline = recognize_trial(OnlineRecognizer(reaching_model, threshold=math.inf), tr)
        np.testing.assert_allclose(online.errors, offline.errors)
        f = first_decision_frame(offline.errors, 1.9, offline.observed)
        if f is None:
            assert online.decision is None
        else:
            assert online.decision.frame == f
            winner = offline.labels[int(np.argmin(offline.errors[f]))]
            assert (online.decision.behaviour, online.decision.object) == winner
            assert log_ratio(offline.errors[f]) > math.log(1.9)
