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
    var = np.full((len(lib.behaviours_), H, 1), sigma ** 2)
    return ResidualNoiseModel(behaviours=list(lib.behaviours_), var=var, counts=np.ones_like(var), dim=3,
                              policy={"horizon": H, "leads": "all"})


def test_names():
    assert mode_names() == ["paper", "reanchored", "calibrated", "tempo", "reject"]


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
    for mode, kw in [("paper", {}), ("reanchored", {"horizon": 4}), ("calibrated", {"calibration": nm}),
                     ("tempo", {"calibration": nm}), ("reject", {"calibration": nm, "reject_threshold": 50.0})]:
        rec = make_recognizer(lib, mode, **kw)
        x0 = np.array([0.1, -0.25, 0.95])
        v0 = np.array([0.3, 0.1, 0.1])
        st = rec.start(0.0, x0, OBJECTS, v0)
        assert len(st.labels) == 6 and np.allclose(st.signals, 1 / 6)
        for k in range(1, 12):
            st = rec.update(k / 30, x0 + v0 * k / 30)
        assert np.isclose(st.signals.sum(), 1.0) and np.all(np.isfinite(st.errors)), mode
        assert not math.isnan(st.ratio)
