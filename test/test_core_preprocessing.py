"""Trimming, differentiation, gap filling, segmentation and the causal velocity estimator on known signals."""

import numpy as np
import pytest

from dmp_recognition import preprocessing as pp


def test_differentiation_of_a_known_signal():
    t = np.arange(0, 3, 1 / 30)
    x = np.column_stack([0.2 * np.sin(2 * t), 0.1 * t**2])
    xs, v, a = pp.differentiate(t, x)
    inner = slice(5, -5)
    np.testing.assert_allclose(v[inner, 0], 0.4 * np.cos(2 * t[inner]), atol=2e-3)
    np.testing.assert_allclose(v[inner, 1], 0.2 * t[inner], atol=1e-9)
    np.testing.assert_allclose(a[inner, 1], 0.2, atol=1e-9)
    np.testing.assert_allclose(xs[inner], x[inner], atol=1e-3)


def test_differentiation_smooths_marker_noise():
    rng = np.random.default_rng(0)
    t = np.arange(0, 3, 1 / 30)
    x = np.column_stack([0.1 * t, np.zeros_like(t)]) + rng.normal(0, 3e-4, (t.size, 2))
    _, v, _ = pp.differentiate(t, x)
    raw = np.diff(x[:, 0]) * 30
    assert np.std(v[5:-5, 0] - 0.1) < 0.5 * np.std(raw - 0.1)


def test_trimming_finds_the_known_motion():
    t = np.arange(0, 4, 1 / 30)
    tau = np.clip((t - 1.0) / 1.5, 0, 1)
    u = tau**3 * (10 - 15 * tau + 6 * tau**2)
    x = np.column_stack([0.5 * u, np.zeros_like(u), np.zeros_like(u)])
    s, e = pp.trim_by_speed(t, x, threshold=0.05)
    speed = 0.5 / 1.5 * 30 * tau**2 * (1 - tau) ** 2  # analytic speed of the minimum-jerk profile
    expected = np.flatnonzero(speed > 0.05)
    assert abs(s - expected[0]) <= 1 and abs(e - 1 - expected[-1]) <= 1


def test_trimming_a_still_recording_is_an_error():
    t = np.arange(0, 1, 1 / 30)
    with pytest.raises(pp.PreprocessingError, match="never exceeds"):
        pp.trim_by_speed(t, np.zeros((t.size, 3)))


def test_fill_gaps_interpolates_and_flags():
    t = np.arange(5.0)
    x = np.array([[0.0], [np.nan], [2.0], [np.nan], [4.0]])
    filled, valid = pp.fill_gaps(t, x)
    np.testing.assert_allclose(filled[:, 0], [0, 1, 2, 3, 4])
    assert valid.tolist() == [True, False, True, False, True]
    with pytest.raises(pp.PreprocessingError, match="no valid"):
        pp.fill_gaps(t, np.full((5, 1), np.nan))


def test_bad_shapes_and_empty_input():
    with pytest.raises(pp.PreprocessingError, match="empty"):
        pp.differentiate(np.zeros(0), np.zeros((0, 3)))
    with pytest.raises(pp.PreprocessingError, match="shape"):
        pp.differentiate(np.arange(5.0), np.zeros((4, 3)))
    with pytest.raises(pp.PreprocessingError, match="strictly increasing"):
        pp.differentiate(np.array([0, 1, 1, 2, 3, 4.0]), np.zeros((6, 1)))
    with pytest.raises(pp.PreprocessingError, match="NaN"):
        pp.to_object_frame(np.zeros((3, 3)), np.array([np.nan, 0, 0]))


def test_segment_motions_splits_at_rests():
    t = np.arange(0, 6, 1 / 30)
    pos = np.zeros_like(t)
    for start in (0.5, 3.5):
        tau = np.clip((t - start) / 1.0, 0, 1)
        pos = pos + 0.4 * tau**3 * (10 - 15 * tau + 6 * tau**2)
    x = np.column_stack([pos, np.zeros_like(pos)])
    segs = pp.segment_motions(t, x)
    assert len(segs) == 2
    assert 0.45 < t[segs[0][0]] < 0.8 and 3.45 < t[segs[1][0]] < 3.8


def test_causal_velocity_is_exact_on_quadratic_motion():
    est = pp.CausalVelocityEstimator(window=5)
    for k in range(8):
        tk = k / 30
        est.push(tk, np.array([0.3 * tk + 0.5 * tk**2, -0.1 * tk]))
    np.testing.assert_allclose(est.velocity(), [0.3 + 7 / 30, -0.1], atol=1e-9)
    est.push(1.0, np.array([np.nan, 0.0]))  # ignored
    np.testing.assert_allclose(est.velocity(), [0.3 + 7 / 30, -0.1], atol=1e-9)
