"""Stress variants are transformations of the same trials: ids/labels kept, stated speed, noise and bursts."""

import math

import numpy as np
import pytest

from dmp_recognition.datasets.reaching import ReachingParameters, generate_trial
from dmp_recognition.evaluation import stress
from dmp_recognition.preprocessing import trim_by_speed

P = ReachingParameters(dropout_prob=0.0)


def _trial(k=0, p=P):
    return generate_trial("R", "LO", np.random.default_rng(100 + k), p, f"R_LO_{k:03d}")


@pytest.fixture(scope="module")
def trials():
    return [_trial(k) for k in range(6)]


def test_variants_keep_ids_labels_and_objects(trials):
    v = stress.stress_variants(trials, seed=3)
    assert len(v) == 4
    for name, (out, _delay) in v.items():
        assert [t.trial_id for t in out] == [t.trial_id for t in trials], name
        assert [(t.behaviour, t.object, t.split) for t in out] == [(t.behaviour, t.object, t.split) for t in trials]
        for a, b in zip(trials, out):
            assert set(a.objects) == set(b.objects)
            for k in a.objects:
                np.testing.assert_allclose(a.objects[k], b.objects[k])
    assert v["onset 3 frames late"][1] == 3 and v["speed x0.7-1.4"][1] == 0


def test_variants_are_reproducible_and_order_independent(trials):
    a = stress.stress_variants(trials, seed=3)
    b = stress.stress_variants(trials[::-1], seed=3)
    for name in a:
        for x, y in zip(a[name][0], b[name][0][::-1]):
            np.testing.assert_array_equal(x.hand, y.hand)


@pytest.mark.parametrize("factor", [0.7, 1.0, 1.4])
def test_time_warp_scales_motion_duration_and_keeps_rests(factor):
    tr = _trial(1, ReachingParameters(dropout_prob=0.0, tremor_sd=0.0, marker_noise_sd=0.0))
    w = stress.time_warp(tr, factor)
    dt = 1.0 / 30.0
    d0 = tr.meta["motion_end_time"] - tr.meta["motion_start_time"]
    assert w.meta["duration"] == pytest.approx(d0 / factor)
    # total length: rests kept, motion / factor (within one frame)
    assert abs((w.t[-1] - w.t[0]) - ((tr.t[-1] - tr.t[0]) - d0 + d0 / factor)) <= dt + 1e-9
    # the speed-trimmed motion (measured from the data) lasts d0 / factor within two frames
    i0, j0 = trim_by_speed(tr.t, tr.hand)
    i1, j1 = trim_by_speed(w.t, w.hand)
    assert abs((j1 - i1) - (j0 - i0) / factor) <= 2.5
    # rest before unchanged, same start and end positions, peak speed x factor
    n0 = int(tr.meta["motion_start_time"] / dt)
    np.testing.assert_allclose(w.hand[:n0], tr.hand[:n0], atol=1e-12)
    np.testing.assert_allclose(w.hand[-1], tr.hand[-1], atol=1e-6)
    v0 = np.linalg.norm(np.diff(tr.hand, axis=0), axis=1).max() / dt
    v1 = np.linalg.norm(np.diff(w.hand, axis=0), axis=1).max() / dt
    assert v1 / v0 == pytest.approx(factor, rel=0.05)


def test_time_warp_keeps_occlusions_and_rejects_bad_factor():
    tr = _trial(2)
    hand = tr.hand.copy()
    hand[30:34] = np.nan
    tr.hand = hand
    w = stress.time_warp(tr, 1.0)
    assert np.isnan(w.hand[30:34]).all() and np.isfinite(w.hand[:30]).all()
    with pytest.raises(stress.StressError):
        stress.time_warp(tr, 0.0)


def test_marker_noise_has_the_stated_size():
    tr = _trial(3)
    rng = np.random.default_rng(0)
    extra = [stress.add_marker_noise(tr, rng).hand - tr.hand for _ in range(20)]
    sd = np.std(np.concatenate(extra))
    want = stress.MARKER_NOISE_SD * math.sqrt(stress.NOISE_SCALE**2 - 1)
    assert want == pytest.approx(0.0003 * 4.899, rel=1e-3)
    assert sd == pytest.approx(want, rel=0.05)
    # total variance = 25 x the generator's white noise (on a noise-only trial)
    flat = _trial(3, ReachingParameters(dropout_prob=0.0, tremor_sd=0.0))
    resid = (
        stress.add_marker_noise(flat, rng).hand
        - _trial(3, ReachingParameters(dropout_prob=0.0, tremor_sd=0.0, marker_noise_sd=0.0)).hand
    )
    assert np.var(resid) == pytest.approx(25 * 0.0003**2, rel=0.15)


def test_dropout_bursts_have_at_most_the_stated_length():
    tr = _trial(4)
    rng = np.random.default_rng(1)
    lengths = []
    for _ in range(200):
        d = stress.add_dropout_bursts(tr, rng, max_len=10, prob=0.05)
        nan = np.isnan(d.hand).all(axis=1)
        assert np.isnan(d.hand).any(axis=1).sum() == nan.sum()  # whole rows
        for k, n in d.meta["stress_bursts"]:
            assert nan[k : k + n].all()
            lengths.append(n)
        assert nan.sum() == sum(n for _, n in d.meta["stress_bursts"])  # the clean trial has no occlusion
        # bursts never touch: no run of masked frames is longer than max_len
        runs = np.diff(np.flatnonzero(np.diff(np.r_[0, nan.astype(int), 0])))[::2]
        assert runs.size == 0 or runs.max() <= 10
    assert max(lengths) == 10 and min(lengths) >= 1
    assert len(set(lengths)) > 5
    with pytest.raises(stress.StressError):
        stress.add_dropout_bursts(tr, rng, max_len=0)


def test_paired_change_counts_lost_and_gained_trials():
    from dmp_recognition.evaluation.comparison import paired_change
    from dmp_recognition.evaluation.metrics import TrialRecord

    def rec(i, right):
        errors = np.array([[0.0, 5.0]] * 3) if right else np.array([[5.0, 0.0]] * 3)
        return TrialRecord(
            trial_id=f"t{i}",
            true_label=("R", "LO"),
            labels=[("R", "LO"), ("L", "LO")],
            t=np.arange(3) / 30,
            errors=errors,
            observed=np.ones(3, bool),
            motion_frames=3,
        )

    clean = [rec(i, r) for i, r in enumerate([1, 1, 1, 1, 0, 0])]
    stressed = [rec(i, r) for i, r in enumerate([1, 0, 0, 0, 1, 0])]
    out = paired_change(clean, stressed, 1.9)
    assert (out["lost"], out["gained"]) == (3, 1)
    assert out["change"] == pytest.approx(-2 / 6)
    assert out["p_mcnemar"] == pytest.approx(0.625)
    with pytest.raises(ValueError):
        paired_change(clean, stressed[::-1], 1.9)


def test_stress_draws_are_independent_draws_of_the_same_trials(trials):
    d = stress.stress_draws(trials, seed=3, draws=3)
    assert set(d) == set(stress.stress_variants(trials, seed=3))
    assert len(d["onset 3 frames late"]) == 1 and d["onset 3 frames late"][0][1] == 3
    first = stress.stress_variants(trials, seed=3)
    for name in ("speed x0.7-1.4", "marker noise x5", "dropout bursts <= 10 frames"):
        assert len(d[name]) == 3
        np.testing.assert_array_equal(d[name][0][0][0].hand, first[name][0][0].hand)  # draw 0 = stress_variants
        for out, _ in d[name]:
            assert [t.trial_id for t in out] == [t.trial_id for t in trials]
    noisy = [out[0].hand for out, _ in d["marker noise x5"]]
    assert not np.allclose(noisy[0], noisy[1], equal_nan=True)  # different seeds, different noise
    with pytest.raises(stress.StressError):
        stress.stress_draws(trials, draws=0)


def test_paired_change_over_draws():
    from dmp_recognition.evaluation.comparison import paired_change_draws
    from dmp_recognition.evaluation.metrics import TrialRecord

    def rec(i, right):
        errors = np.array([[0.0, 5.0]] * 3) if right else np.array([[5.0, 0.0]] * 3)
        return TrialRecord(
            trial_id=f"t{i}",
            true_label=("R", "LO"),
            labels=[("R", "LO"), ("L", "LO")],
            t=np.arange(3) / 30,
            errors=errors,
            observed=np.ones(3, bool),
            motion_frames=3,
        )

    clean = [rec(i, 1) for i in range(10)]
    draws = [[rec(i, i >= k) for i in range(10)] for k in (1, 2, 3)]  # lose 1, 2, 3 trials
    out = paired_change_draws(clean, draws, 1.9)
    assert out["draws"] == 3 and out["change"] == pytest.approx(-0.2)
    assert out["change_se"] == pytest.approx(np.std([-0.1, -0.2, -0.3], ddof=1) / math.sqrt(3))
    assert (out["lost"], out["gained"]) == (2.0, 0.0)
    assert 0 < out["p"] < 1
    one = paired_change_draws(clean, draws[:1], 1.9)
    assert one["draws"] == 1 and one["change_se"] == 0.0 and one["p"] == pytest.approx(1.0)
    same = paired_change_draws(clean, [clean, clean], 1.9)
    assert same["change"] == 0.0 and same["p"] == 1.0
