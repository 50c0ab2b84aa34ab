"""Calibrated likelihood: recovers a known noise level; the temperature fit; the generating hypothesis wins."""

from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.recognition.likelihood import (
    CalibratedError,
    CalibrationError,
    ResidualNoiseModel,
    collect_residuals,
    fit_temperature,
)
from dmp_recognition.recognition.modes import make_recognizer
from dmp_recognition.recognition.rollout_policies import OpenLoopFromOnset

MODEL = Path(__file__).parent / "data" / "model_reaching"
GOALS = np.array([[0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
DT = 1 / 30


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(MODEL)


def test_fit_recovers_known_sigma_by_lead_and_progress():
    rng = np.random.default_rng(0)
    n = 20000
    lead = rng.integers(1, 6, n)
    prog = rng.random(n)
    sigma = 0.002 * lead * np.where(prog < 0.5, 1.0, 2.0)  # m, grows with lead, doubles after half-way
    r = rng.normal(0, 1, (n, 3)) * sigma[:, None]
    nm = ResidualNoiseModel.fit({"A": (lead, prog, (r**2).sum(1))}, dim=3, progress_bins=2)
    for ld in range(1, 6):
        assert nm.sigma("A", ld, 0.25) == pytest.approx(0.002 * ld, rel=0.05)
        assert nm.sigma("A", ld, 0.75) == pytest.approx(0.004 * ld, rel=0.05)
    with pytest.raises(CalibrationError, match="no residuals of behaviour"):
        nm.sigma("B", 1)


def test_end_to_end_recovers_marker_noise(lib):
    """Open-loop rollouts of the library itself + 3 mm white noise: the residual model finds 3 mm at every lead."""
    rng = np.random.default_rng(1)
    eps = []
    for b in lib.behaviours_:
        for j in range(2):
            for _ in range(8):
                x0 = np.array([0.10, -0.25, 0.95]) + rng.normal(0, 0.02, 3)
                v0 = np.array([0.35, 0.05, 0.12]) + rng.normal(0, 0.03, 3)
                xs = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index(b), j]
                eps.append(
                    {
                        "t": np.arange(41) * DT,
                        "x": xs + rng.normal(0, 0.003, xs.shape),
                        "x0": x0,
                        "v0": v0,
                        "goals": GOALS,
                        "behaviour": b,
                        "object_index": j,
                    }
                )
    res = collect_residuals(lib, eps, lambda: OpenLoopFromOnset(dt=DT))
    nm = ResidualNoiseModel.fit(res, dim=3, max_lead=40)
    sig = np.sqrt(nm.var[:, :, 0])
    # 16 residuals (48 squared components) per lead: each lead within 40 % (4 sd), pooled within 5 %
    assert np.all(np.abs(sig / 0.003 - 1) < 0.4), sig
    assert np.sqrt(np.mean(sig**2, axis=1)) == pytest.approx(np.full(3, 0.003), rel=0.05)


def test_temperature_recovers_known_scale():
    """Scores drawn so that softmax(-0.2 * score) is the true posterior: the fit finds 0.2."""
    rng = np.random.default_rng(2)
    hist, idx = [], []
    for _ in range(400):
        logits = rng.normal(0, 3, 4)
        p = np.exp(logits - logits.max())
        p /= p.sum()
        true = rng.choice(4, p=p)
        hist.append((-logits / 0.2)[None])
        idx.append(true)
    assert fit_temperature(hist, idx) == pytest.approx(0.2, rel=0.15)


def test_calibrated_mode_generating_hypothesis_wins(lib):
    H = 5
    var = np.full((3, H, 1), 0.003**2)
    nm = ResidualNoiseModel(
        behaviours=list(lib.behaviours_), var=var, counts=np.ones_like(var), dim=3, policy={"horizon": H}
    )
    rng = np.random.default_rng(4)
    for b in lib.behaviours_:
        for j in range(2):
            x0, v0 = np.array([0.10, -0.25, 0.95]), np.array([0.35, 0.05, 0.12])
            xs = lib.simulate(x0, v0, GOALS, 40, DT)[:, lib.behaviour_index(b), j] + rng.normal(0, 5e-4, (41, 3))
            rec = make_recognizer(lib, "calibrated", calibration=nm)
            rec.start(0.0, x0, {"LO": GOALS[0], "RO": GOALS[1]}, v0)
            for k in range(1, 41):
                st = rec.update(k * DT, xs[k])
            assert st.labels[st.best] == (b, ("LO", "RO")[j])
            assert st.decision is not None and (st.decision.behaviour, st.decision.object) == st.labels[st.best]


def test_cost_matches_flat_interface(lib):
    var = np.full((3, 2, 1), 0.01**2)
    nm = ResidualNoiseModel(behaviours=list(lib.behaviours_), var=var, counts=np.ones_like(var), dim=3)
    em = CalibratedError(nm)
    em.bind([(b, o) for b in lib.behaviours_ for o in ("LO", "RO")])
    pred = np.zeros((6, 3))
    obs = np.array([0.01, 0.0, 0.0])
    c = em.cost(pred, obs, 1)
    assert c == pytest.approx(np.full(6, 0.5 + 1.5 * np.log(1e-4)))
    assert em.last_z2[0, :, 0] == pytest.approx(np.full(6, 1 / 3))
