"""The second reaching generator: reproducible, every behaviour ends at the object, some trials without a
lateral approach, a log-normal speed profile over the requested span, any frame rate."""

import math

import numpy as np
import pytest

from dmp_recognition import preprocessing as pp
from dmp_recognition.datasets.reaching_alt import (
    AltReachingParameters,
    bezier,
    generate,
    generate_reaching_alt,
    lognormal_progress,
)


@pytest.fixture(scope="module")
def alt():
    return generate_reaching_alt(seed=3)


def test_set_shape_split_and_reproducibility(alt):
    assert len(alt.trials) == 300 and len(alt.train) == 180 and len(alt.test) == 120
    assert len({t.trial_id for t in alt.trials}) == 300
    again = generate_reaching_alt(AltReachingParameters(repetitions=4), seed=3)
    same = generate_reaching_alt(AltReachingParameters(repetitions=4), seed=3)
    assert all(np.array_equal(a.hand, b.hand, equal_nan=True) for a, b in zip(again.trials, same.trials))
    assert alt.generator["name"] == "dmp_recognition.datasets.reaching_alt" and "Bezier" in alt.description


def test_every_behaviour_ends_at_the_object(alt):
    for b in ("R", "D", "L"):
        ends = [
            np.linalg.norm(t.hand[np.isfinite(t.hand[:, 0])][-1] - t.objects[t.object])
            for t in alt.trials
            if t.behaviour == b
        ]
        assert np.median(ends) < 0.02, b


def test_lateral_approach_is_sometimes_absent(alt):
    kinds = {t.meta["curvature"] for t in alt.trials if t.behaviour != "D"}
    assert kinds == {"normal", "weak", "absent"}
    absent = [abs(t.meta["lateral_m"]) for t in alt.trials if t.meta["curvature"] == "absent"]
    assert max(absent) < 0.03
    signs = {b: np.sign([t.meta["lateral_m"] for t in alt.trials if t.behaviour == b]) for b in ("R", "L")}
    assert (signs["R"] <= 0).all() and (signs["L"] >= 0).all()


def test_lognormal_progress_spans_the_duration():
    t = np.linspace(-0.5, 3.0, 3501)
    u = lognormal_progress(t, 1.2, 0.3)
    assert np.all(np.diff(u) >= 0) and u[0] == 0.0 and u[-1] < 1.0
    assert u[np.searchsorted(t, 0.0)] == pytest.approx(0.02, abs=1e-3)
    assert u[np.searchsorted(t, 1.2)] == pytest.approx(0.98, abs=1e-3)
    v = np.diff(u)
    assert np.argmax(v) < np.searchsorted(t, 0.6)  # asymmetric: the speed peaks in the first half


def test_bezier_ends_and_rate():
    pts = np.array([[0, 0, 0], [1, 1, 0], [2, 1, 0], [3, 0, 0]], dtype=float)
    assert np.allclose(bezier(np.array([0.0, 1.0]), pts), pts[[0, 3]])
    fast = generate("reaching_alt", seed=1, repetitions=2, rate_hz=120.0)
    assert pp.measured_rate(fast.trials[0].t) == pytest.approx(120.0) and fast.rate_hz == 120.0
    assert len(generate("reaching", seed=1, repetitions=2).trials) == 12
    with pytest.raises(ValueError, match="unknown generator"):
        generate("spiral")
    assert math.isfinite(pp.speed(fast.trials[0].t, fast.trials[0].hand).max())
