"""Tempo adaptation recovers a known time-scale; the reject option rejects an unknown behaviour."""

import math
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.evaluation.comparison import library_subset
from dmp_recognition.recognition.likelihood import ResidualNoiseModel, collect_residuals
from dmp_recognition.recognition.modes import make_recognizer
from dmp_recognition.recognition.reanchored import ReanchoredRollout
from dmp_recognition.recognition.recognizer import RecognizerInputError
from dmp_recognition.recognition.tempo import TempoError, check_tempos, estimate_tempo

MODEL = Path(__file__).parent / "data" / "model_reaching"
GOALS = np.array([[0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
OBJECTS = {"LO": GOALS[0], "RO": GOALS[1]}
DT = 1 / 30
TEMPO_TOLERANCE = 0.08  # stated tolerance on the recovered time-scale


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(MODEL)


def noise(behaviours, H=8, sigma=0.003):
    var = np.full((len(behaviours), H, 1), sigma**2)
    return ResidualNoiseModel(
        behaviours=list(behaviours), var=var, counts=np.ones_like(var), dim=3, policy={"horizon": H}
    )


def scaled_trajectory(lib, behaviour, obj, s, frames=30):
    """The hypothesis' motion played s times faster: y(t) = x(s t) (fine simulation, then resampled)."""
    x0, u0 = np.array([0.10, -0.25, 0.95]), np.array([0.30, 0.05, 0.10])
    fine = 1 / 300
    xs = lib.simulate(x0, u0, GOALS, int(frames * DT * s / fine) + 2, fine)[:, lib.behaviour_index(behaviour), obj]
    tt = np.arange(frames + 1) * DT * s
    grid = np.arange(xs.shape[0]) * fine
    return x0, u0 * s, np.column_stack([np.interp(tt, grid, xs[:, d]) for d in range(3)])


@pytest.mark.parametrize("s", [0.8, 1.25])
def test_tempo_recovers_known_time_scale(lib, s):
    grid = tuple(np.round(np.arange(0.6, 1.61, 0.1), 2))
    rec = make_recognizer(lib, "tempo", calibration=noise(lib.behaviours_), tempos=grid)
    x0, v0, xs = scaled_trajectory(lib, "R", 1, s)
    rec.start(0.0, x0, OBJECTS, v0)
    for k in range(1, len(xs)):
        st = rec.update(k * DT, xs[k])
    h = st.labels.index(("R", "RO"))
    assert st.best == h
    assert abs(rec.tempo_estimates()[h] - s) <= TEMPO_TOLERANCE


def test_estimate_tempo_parabola():
    tempos = np.array([0.8, 1.0, 1.25])
    log_s = np.log(tempos)
    scores = (log_s - np.log(1.1)) ** 2
    assert estimate_tempo(tempos, scores[None])[0] == pytest.approx(1.1, rel=1e-6)
    with pytest.raises(TempoError):
        check_tempos([1.0, 0.9])


def run(rec, xs, x0, v0):
    st = rec.start(0.0, x0, OBJECTS, v0)
    for k in range(1, len(xs)):
        st = rec.update(k * DT, xs[k])
    return st


def fitted_noise(lib, known, H=8, seed=11, noise_m=5e-4):
    """Noise model of the re-anchored predictions fitted on held-out known motions (the calibration protocol:
    other onsets and another noise draw than the test motions)."""
    rng = np.random.default_rng(seed)
    eps = []
    for b in known:
        for j in range(2):
            for _ in range(4):
                x0 = np.array([0.10, -0.25, 0.95]) + rng.normal(0, 0.01, 3)
                v0 = np.array([0.35, 0.05, 0.12]) + rng.normal(0, 0.02, 3)
                xs = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index(b), j]
                eps.append(
                    {
                        "t": np.arange(41) * DT,
                        "x": xs + rng.normal(0, noise_m, xs.shape),
                        "x0": x0,
                        "v0": v0,
                        "goals": GOALS,
                        "behaviour": b,
                        "object_index": j,
                    }
                )
    res = collect_residuals(lib, eps, lambda: ReanchoredRollout(horizon=H))
    return ResidualNoiseModel.fit(res, dim=3, max_lead=H, policy={"horizon": H, "leads": "all"})


@pytest.mark.parametrize("score", ["nll", "euclidean"])
def test_reject_unknown_behaviour_accepts_known(lib, score):
    rng = np.random.default_rng(5)
    known = library_subset(lib, ["R", "D"])
    nm = fitted_noise(lib, ["R", "D"])
    nm.temperature = 0.02  # the order of the fitted temperatures (overlapping predictions are correlated)
    threshold = 19.0 if score == "nll" else 1.9
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    sim = lib.simulate(x0, v0, GOALS, 40, DT)
    kw = dict(calibration=nm, reject_threshold=4.0, threshold=threshold, reject_min_predictions=36, score=score)
    # an unknown behaviour: the hand moves up and back, away from both objects (nothing in the library does)
    t = np.arange(41) * DT
    away = np.array([-0.25, 0.0, 0.35])
    xs = x0 + away[None] * (t - 0.3 * t**2)[:, None] + rng.normal(0, 5e-4, (41, 3))
    st = run(make_recognizer(known, "reject", **kw), xs, xs[0], away)
    assert st.rejected and st.decision is None
    # the same without the reject option: the recognizer does pick a (necessarily wrong) known action
    plain = {"calibration": nm} if score == "nll" else {"horizon": 8}
    st = run(
        make_recognizer(known, "calibrated" if score == "nll" else "reanchored", threshold=threshold, **plain),
        xs,
        xs[0],
        away,
    )
    assert st.decision is not None and not st.rejected
    for b in ("R", "D"):  # known behaviours: decided correctly, not rejected
        for j in range(2):
            xs = sim[:, lib.behaviour_index(b), j] + rng.normal(0, 5e-4, (41, 3))
            st = run(make_recognizer(known, "reject", **kw), xs, x0, v0)
            assert not st.rejected and st.decision is not None
            assert (st.decision.behaviour, st.decision.object) == (b, ("LO", "RO")[j])


@pytest.mark.parametrize("s", [0.8, 1.25])
def test_shared_tempo_scores_every_hypothesis_at_the_best_tempo(lib, s):
    """tempo_pooling="shared": the generating hypothesis wins at (about) its tempo, and every hypothesis is scored in
    that same tempo column, so the others cannot escape to their own best tempo (their scores are >= per-hypothesis
    pooling's, equal for the winner)."""
    grid = (0.7, 0.85, 1.0, 1.2, 1.4)
    shared = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf, tempos=grid, tempo_pooling="shared")
    own = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf, tempos=grid)
    x0, v0, xs = scaled_trajectory(lib, "R", 1, s)
    for rec in (shared, own):
        rec.start(0.0, x0, OBJECTS, v0)
        for k in range(1, len(xs)):
            st = rec.update(k * DT, xs[k])
        assert st.labels[st.best] == ("R", "RO")
    col = int(np.unravel_index(np.argmin(shared._comp), shared._comp.shape)[1])
    assert abs(grid[col] - s) <= 0.16  # the grid point next to the true time-scale
    np.testing.assert_array_equal(shared._errors, shared._comp[:, col])
    np.testing.assert_allclose(own._comp, shared._comp)  # same (hypothesis, tempo) scores, pooled differently
    assert np.all(shared._errors >= own._errors - 1e-12)
    assert shared._errors[st.best] == pytest.approx(own._errors[st.best])
    with pytest.raises(RecognizerInputError, match="tempo_pooling"):
        make_recognizer(lib, "reanchored", tempos=grid, tempo_pooling="median")
