"""The on-disk trial format, the generator's documented properties, the 60/40 split and LASA."""

import json

import numpy as np
import pytest

from dmp_recognition.datasets.reaching import ReachingParameters, generate_reaching
from dmp_recognition.datasets.trials import Trial, TrialFormatError, TrialSet, read_trials, write_trials
from dmp_recognition.preprocessing import speed


def test_round_trip_keeps_everything(tmp_path, reaching_set):
    small = TrialSet(trials=reaching_set.trials[::25], objects=reaching_set.objects,
                     behaviours=reaching_set.behaviours, generator=reaching_set.generator)
    write_trials(tmp_path, small)
    back = read_trials(tmp_path)
    assert [tr.trial_id for tr in back.trials] == [tr.trial_id for tr in small.trials]
    for a, b in zip(small.trials, back.trials):
        np.testing.assert_allclose(a.t, b.t, rtol=1e-8)
        np.testing.assert_allclose(a.hand, b.hand, rtol=1e-7, atol=1e-9)  # NaN rows survive (equal_nan)
        assert np.array_equal(np.isnan(a.hand), np.isnan(b.hand))
        assert a.label == b.label and a.split == b.split
        for name in a.objects:
            np.testing.assert_allclose(a.objects[name], b.objects[name], atol=1e-9)
    assert back.generator["seed"] == 2010
    assert [tr.trial_id for tr in read_trials(tmp_path, split="test").trials] == [
        tr.trial_id for tr in small.trials if tr.split == "test"]


def test_bad_trial_folders_are_reported(tmp_path):
    with pytest.raises(TrialFormatError, match="no trial manifest"):
        read_trials(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(TrialFormatError, match="not a dmp_recognition.trials manifest"):
        read_trials(tmp_path)
    with pytest.raises(TrialFormatError, match="shape"):
        Trial(t=np.arange(3.0), hand=np.zeros((4, 3)), objects={})
    with pytest.raises(TrialFormatError, match="not among"):
        Trial(t=np.arange(3.0), hand=np.zeros((3, 3)), objects={"A": np.zeros(3)}, object="B")


def test_split_is_sixty_forty_per_class(reaching_set):
    assert len(reaching_set.trials) == 300
    for c in reaching_set.classes:
        tr = [t for t in reaching_set.trials if t.label == c]
        assert len(tr) == 50 and sum(t.split == "train" for t in tr) == 30


def test_generator_realism(reaching_set):
    tr = reaching_set.trials[0]
    s = speed(tr.t, tr.hand)
    assert s[3:8].max() < 0.05 and s[-8:-3].max() < 0.05  # rests at both ends, so trimming matters
    peak = int(np.argmax(s))
    assert 5 < peak < len(s) - 5  # bell-shaped: peak inside the motion
    durations = [t.meta["duration"] for t in reaching_set.trials]
    assert 0.8 < min(durations) and max(durations) < 2.0 and np.std(durations) > 0.1
    assert any(t.meta["weak_curvature"] for t in reaching_set.trials)
    assert sum(t.meta["dropped_frames"] for t in reaching_set.trials) > 0


def test_generator_is_reproducible_and_stress_switches_work():
    p = ReachingParameters(repetitions=2)
    a, b = generate_reaching(p, seed=5), generate_reaching(p, seed=5)
    np.testing.assert_array_equal(np.nan_to_num(a.trials[3].hand), np.nan_to_num(b.trials[3].hand))
    fast = generate_reaching(ReachingParameters(repetitions=2, speed_scale=(1.4, 1.4)), seed=5)
    assert fast.trials[0].meta["duration"] == pytest.approx(a.trials[0].meta["duration"] / 1.4, rel=1e-9)


def test_lasa_loader():
    from dmp_recognition.datasets.lasa import load_lasa, shape_names

    names = shape_names()
    assert len(names) == 26 and not any(n.startswith("Multi") for n in names)
    ts = load_lasa(shapes=names[:2])
    assert len(ts.train) == 8 and len(ts.test) == 6 and ts.dim == 2
    for tr in ts.trials:
        assert np.linalg.norm(tr.hand[-1]) < 1e-6  # every demo ends at the origin (the goal)
