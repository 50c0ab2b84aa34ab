"""Long-horizon fit gate: scores from the short leads only (same as a short-horizon recognizer), fit from long."""

from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.recognition.likelihood import ResidualNoiseModel
from dmp_recognition.recognition.modes import ModeError, make_recognizer

MODEL = Path(__file__).parent / "data" / "model_reaching"
GOALS = np.array([[0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
OBJECTS = {"LO": GOALS[0], "RO": GOALS[1]}
DT = 1 / 30


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(MODEL)


def noise(behaviours, H, sigma=0.003):
    var = np.full((len(behaviours), H, 1), sigma**2)
    return ResidualNoiseModel(
        behaviours=list(behaviours), var=var, counts=np.ones_like(var), dim=3, policy={"horizon": H}
    )


def run(rec, xs, x0, v0):
    states = [rec.start(0.0, x0, OBJECTS, v0)]
    for k in range(1, len(xs)):
        states.append(rec.update(k * DT, xs[k]))
    return states


def test_score_horizon_scores_like_the_short_horizon(lib):
    rng = np.random.default_rng(3)
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    xs = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index("L"), 0] + rng.normal(0, 1e-3, (41, 3))
    xs[12:15] = np.nan  # an occlusion: predictions keep their time grid in both pipelines
    short = run(make_recognizer(lib, "reanchored", horizon=3, threshold=np.inf), xs, x0, v0)
    long_ = run(
        make_recognizer(
            lib,
            "reject",
            calibration=noise(lib.behaviours_, 15),
            horizon=15,
            score_horizon=3,
            score="euclidean",
            threshold=np.inf,
            reject_threshold=np.inf,
        ),
        xs,
        x0,
        v0,
    )
    e_s = np.array([s.errors for s in short])
    e_l = np.array([s.errors for s in long_])
    np.testing.assert_allclose(e_l, e_s, rtol=1e-5, atol=1e-9)
    every = run(
        make_recognizer(
            lib,
            "reject",
            calibration=noise(lib.behaviours_, 15),
            horizon=15,
            score="euclidean",
            threshold=np.inf,
            reject_threshold=np.inf,
        ),
        xs,
        x0,
        v0,
    )
    assert np.array([s.errors for s in every])[-1].min() > 2 * e_l[-1].min()  # the long leads were left out


def test_fit_from_long_leads_is_larger_for_a_misfit(lib):
    # a motion no hypothesis generated: its long-lead fit exceeds its short-lead fit by more than a known one's
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    t = np.arange(41) * DT
    away = np.array([-0.25, 0.0, 0.35])
    unknown = x0 + away[None] * (t - 0.3 * t**2)[:, None]
    known = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index("R"), 1]
    fits = {}
    for name, xs, v in (("unknown", unknown, away), ("known", known, v0)):
        for lead in (1, 10):
            rec = make_recognizer(
                lib,
                "reject",
                calibration=noise(lib.behaviours_, 15),
                horizon=15,
                score_horizon=3,
                fit_min_lead=lead,
                score="euclidean",
                threshold=np.inf,
                reject_threshold=np.inf,
                reject_min_predictions=5,
            )
            fits[name, lead] = np.nanmax([s.fit for s in run(rec, xs, xs[0], v)])
    assert fits["unknown", 10] > fits["unknown", 1] > fits["known", 10]


def test_bad_gate_parameters(lib):
    with pytest.raises(ModeError):
        make_recognizer(lib, "reanchored", score_horizon=3)
    with pytest.raises(Exception, match="score_horizon"):
        make_recognizer(lib, "reject", calibration=noise(lib.behaviours_, 5), reject_threshold=2.0, score_horizon=0)
    with pytest.raises(Exception, match="fit_min_lead"):
        make_recognizer(lib, "reject", calibration=noise(lib.behaviours_, 5), reject_threshold=2.0, fit_min_lead=0)


@pytest.mark.parametrize("retract", [False, True])
def test_retract_flags_a_misfit_after_the_decision(lib, retract):
    rng = np.random.default_rng(8)
    x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
    xs = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index("R"), 1] + rng.normal(0, 5e-4, (41, 3))
    k = 18  # from here on the hand leaves the known motion: back and up, away from both objects
    xs[k:] = xs[k] + np.array([-0.6, 0.0, 0.5])[None] * (np.arange(41 - k) * DT)[:, None] ** 1.5
    rec = make_recognizer(
        lib,
        "reject",
        calibration=noise(lib.behaviours_, 10, sigma=0.01),
        horizon=10,
        score_horizon=3,
        score="euclidean",
        threshold=1.05,
        reject_threshold=4.0,
        reject_min_predictions=20,
        retract=retract,
    )
    states = run(rec, xs, x0, v0)
    st = states[-1]
    assert st.decision is not None and (st.decision.behaviour, st.decision.object) == ("R", "RO")
    assert st.decision.frame < k
    assert st.rejected is retract
    assert all(not s.rejected for s in states[: st.decision.frame + 1])
