"""Baselines on small synthetic trials: they separate distinct classes, use only past frames, and give
records the metrics accept."""

import numpy as np
import pytest

from dmp_recognition.baselines import BaselineError, DTWNearestNeighbour, EuclideanKNN, GaussianPrefix, motion_of_trial
from dmp_recognition.datasets.trials import Trial
from dmp_recognition.evaluation.metrics import forced_accuracy, summarise

RATE = 30.0


def trial(cls, k, rng, split="train"):
    """Rest, a 1 s minimum-jerk reach bending up (cls A) or down (cls B), rest; 2-D, metres."""
    t = np.arange(0, 2.0, 1 / RATE)
    tau = np.clip((t - 0.4) / 1.0, 0, 1)
    u = tau**3 * (10 - 15 * tau + 6 * tau**2)
    bend = (0.05 if cls == "A" else -0.05) * np.sin(np.pi * u)
    x = np.column_stack([0.4 * u, bend]) + rng.normal(0, 0.0005, (len(t), 2))
    return Trial(
        t=t,
        hand=x,
        objects={"o": np.array([0.4, 0.0])},
        behaviour=cls,
        object="o",
        trial_id=f"{cls}{k}{split}",
        split=split,
    )


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    train = [trial(c, k, rng) for c in "AB" for k in range(6)]
    test = [trial(c, k, rng, "test") for c in "AB" for k in range(4)]
    return train, test


@pytest.mark.parametrize("cls", [DTWNearestNeighbour, EuclideanKNN, GaussianPrefix])
def test_baselines_classify_and_are_causal(cls, data):
    train, test = data
    b = cls().fit(train)
    recs = b.records(test)
    assert forced_accuracy(recs, [0.5])[0.5] == 1.0
    s = summarise(recs, 1.5)
    assert 0 <= s["accuracy"] <= 1 and s["trials"] == len(test)
    # causality: the scores of a prefix do not depend on later frames
    _, xs, obs = motion_of_trial(test[0])
    full = b.scores(xs, obs)
    k = len(xs) // 2
    np.testing.assert_allclose(b.scores(xs[:k], obs[:k]), full[:k], rtol=1e-9, atol=1e-12)


def test_unfitted_and_unlabelled(data):
    with pytest.raises(BaselineError, match="not fitted"):
        GaussianPrefix().record(data[1][0])
    bad = Trial(t=data[0][0].t, hand=data[0][0].hand, objects=data[0][0].objects)
    with pytest.raises(BaselineError, match="no label"):
        EuclideanKNN().fit([bad])
