"""Mode registry / factory: names, parameters, errors; paper mode is the unchanged OnlineRecognizer."""

import math
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.recognition.extended import ExtendedRecognizer
from dmp_recognition.recognition.likelihood import CalibrationError, ResidualNoiseModel
from dmp_recognition.recognition.modes import ModeError, make_recognizer, mode_names
from dmp_recognition.recognition.recognizer import OnlineRecognizer

MODEL = Path(__file__).parent / "data" / "model_reaching"
OBJECTS = {"LO": np.array([0.45, 0.17, 1.15]), "RO": np.array([0.45, -0.17, 1.15])}


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(MODEL)


def noise_model(lib, H=5, sigma=0.01):
    var = np.full((len(lib.behaviours_), H, 1), sigma**2)
    return ResidualNoiseModel(
        behaviours=list(lib.behaviours_),
        var=var,
        counts=np.ones_like(var),
        dim=3,
        policy={"horizon": H, "leads": "all"},
    )


def test_names():
    assert mode_names() == ["paper", "reanchored", "calibrated", "tempo", "reject", "fused", "fused_reject"]


def test_paper_mode_is_plain_online_recognizer(lib):
    rec = make_recognizer(lib)
    assert type(rec) is OnlineRecognizer and rec.threshold == 1.9
    assert make_recognizer(lib, "paper", threshold=3.0).threshold == 3.0


def test_unknown_mode_and_parameter(lib):
    with pytest.raises(ModeError, match="unknown recognizer mode"):
        make_recognizer(lib, "fancy")
    with pytest.raises(ModeError, match="no parameter"):
        make_recognizer(lib, "paper", horizon=3)
    with pytest.raises(ModeError, match="horizon"):
        make_recognizer(lib, "reanchored", horizon=0)
    with pytest.raises(ModeError, match="calibration"):
        make_recognizer(lib, "calibrated")
    with pytest.raises(ModeError, match="reject_threshold"):
        make_recognizer(lib, "reject", calibration=noise_model(lib))


def test_calibration_file_roundtrip_and_errors(lib, tmp_path):
    nm = noise_model(lib)
    nm.temperature = 0.1
    path = nm.save(tmp_path / "cal.json")
    rec = make_recognizer(lib, "calibrated", calibration=str(path))
    assert isinstance(rec, ExtendedRecognizer) and rec.rollout_policy.horizon == 5
    assert rec.error_model.temperature == pytest.approx(0.1)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        make_recognizer(lib, "calibrated", calibration=tmp_path / "bad.json")
    with pytest.raises(CalibrationError, match="does not exist"):
        make_recognizer(lib, "calibrated", calibration=tmp_path / "missing.json")


def test_every_mode_runs_online(lib):
    nm = noise_model(lib)
    for mode, kw in [
        ("paper", {}),
        ("reanchored", {"horizon": 4}),
        ("calibrated", {"calibration": nm}),
        ("tempo", {"calibration": nm}),
        ("reject", {"calibration": nm, "reject_threshold": 50.0}),
    ]:
        rec = make_recognizer(lib, mode, **kw)
        x0 = np.array([0.1, -0.25, 0.95])
        v0 = np.array([0.3, 0.1, 0.1])
        st = rec.start(0.0, x0, OBJECTS, v0)
        assert len(st.labels) == 6 and np.allclose(st.signals, 1 / 6)
        for k in range(1, 12):
            st = rec.update(k / 30, x0 + v0 * k / 30)
        assert np.isclose(st.signals.sum(), 1.0) and np.all(np.isfinite(st.errors)), mode
        assert not math.isnan(st.ratio)


def test_reject_with_euclidean_score_keeps_reanchored_scores(lib):
    """score="euclidean": the scores are exactly the re-anchored mode's; the noise model only adds the fit."""
    nm = noise_model(lib, H=4)
    a = make_recognizer(lib, "reanchored", horizon=4, threshold=math.inf)
    b = make_recognizer(lib, "reject", calibration=nm, reject_threshold=math.inf, score="euclidean", threshold=math.inf)
    x0, v0 = np.array([0.1, -0.25, 0.95]), np.array([0.3, 0.1, 0.1])
    sa, sb = a.start(0.0, x0, OBJECTS, v0), b.start(0.0, x0, OBJECTS, v0)
    for k in range(1, 15):
        x = x0 + v0 * k / 30 + 0.02 * np.sin(k / 4)
        sa, sb = a.update(k / 30, x), b.update(k / 30, x)
    np.testing.assert_array_equal(sa.errors, sb.errors)
    assert math.isnan(sa.fit) and math.isfinite(sb.fit) and sb.fit > 0
    with pytest.raises(ModeError, match="score"):
        make_recognizer(lib, "reject", calibration=nm, reject_threshold=3.0, score="cosine")


def test_accuracy_first_operating_point_spends_the_budget():
    """Every record is decided correctly at any threshold, later for larger ones: the chosen point is the
    latest threshold whose mean decision time stays within the 30 % budget."""
    from dmp_recognition.evaluation.comparison import choose_threshold_within, sweep
    from dmp_recognition.evaluation.metrics import TrialRecord

    F = 50
    recs = []
    for i in range(6):
        e = np.zeros((F, 2))
        e[:, 1] = (0.05 + 0.01 * i) * np.arange(F)  # the true hypothesis (column 0) gains steadily
        recs.append(
            TrialRecord(
                trial_id=str(i),
                true_label=("A", "o"),
                labels=[("A", "o"), ("B", "o")],
                t=np.arange(F) / 30,
                errors=e,
                observed=np.ones(F, bool),
                motion_frames=F,
            )
        )
    thresholds = tuple(np.exp(np.linspace(0.01, 2.0, 40)))
    row = choose_threshold_within(recs, 0.3, thresholds)
    assert row["accuracy"] == 1.0 and row["earliness_all"] <= 0.3
    later = [r for r in sweep(recs, thresholds) if r["threshold"] > row["threshold"]]
    assert later and all(r["earliness_all"] > 0.3 for r in later)
    assert choose_threshold_within(recs, 0.0, thresholds) is None
