"""One recognizer factory: the node, the CLIs and the experiments build every mode through it, and every mode
honours the stream's rate and the horizon parameters."""

import math
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.recognition.factory import make_recognizer, model_rate
from dmp_recognition.recognition.likelihood import ResidualNoiseModel
from dmp_recognition.recognition.modes import ModeError
from dmp_recognition.ros.params import RecognizerParams

DEFAULT_HORIZON_S = RecognizerParams.__dataclass_fields__["rollout_horizon"].default  # ~rollout_horizon

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def lib():
    return BehaviourLibrary.load(DATA / "model_reaching_ft")


def noise_model(lib, H=3, rate_hz=None):
    var = np.full((len(lib.behaviours_), H, 1), 0.01**2)
    policy = {"horizon": H, "leads": "all", **({"rate_hz": rate_hz} if rate_hz else {})}
    return ResidualNoiseModel(behaviours=list(lib.behaviours_), var=var, counts=np.ones_like(var), dim=3, policy=policy)


def test_shipped_model_rate_is_30_hz(lib):
    assert model_rate(lib) == 30.0


@pytest.mark.parametrize("mode", ["reanchored", "calibrated", "tempo", "reject"])
def test_node_factory_runs_every_mode_at_the_node_rate(lib, mode):
    """~rollout_rate_hz reaches every mode (it was only applied in paper mode)."""
    from dmp_recognition.ros.recognizer_node import make_recognizer as node_factory

    params = {"horizon": 3}
    if mode != "reanchored":
        params["calibration"] = noise_model(lib, H=6, rate_hz=60.0)
    if mode == "reject":
        params["reject_threshold"] = 5.0
    rec = node_factory(mode, lib, threshold=1.5, rate_hz=60.0, rollout_horizon=DEFAULT_HORIZON_S, mode_params=params)
    assert rec.rate_hz == 60.0
    assert rec.rollout_policy.dt == pytest.approx(1 / 60)
    assert rec.rollout_policy.horizon == 6  # 3 frames at the model's 30 Hz = 0.1 s = 6 frames at 60 Hz
    assert rec.velocity_window == 9  # the span of 5 frames at 30 Hz


def test_node_rollout_horizon_sets_the_prediction_horizon(lib):
    """~rollout_horizon (s) is the prediction horizon of the re-anchored modes (it was silently ignored)."""
    from dmp_recognition.ros.recognizer_node import UnknownModeError
    from dmp_recognition.ros.recognizer_node import make_recognizer as node_factory

    rec = node_factory("reanchored", lib, threshold=1.5, rate_hz=30.0, rollout_horizon=0.3, mode_params={})
    assert rec.rollout_policy.horizon == 9
    rec = node_factory("reanchored", lib, threshold=1.5, rate_hz=100.0, rollout_horizon=0.3, mode_params={})
    assert rec.rollout_policy.horizon == 30
    # at its default the mode's own horizon applies
    rec = node_factory(
        "reanchored", lib, threshold=1.5, rate_hz=30.0, rollout_horizon=DEFAULT_HORIZON_S, mode_params={"horizon": 3}
    )
    assert rec.rollout_policy.horizon == 3
    with pytest.raises(UnknownModeError, match="horizon once"):
        node_factory("reanchored", lib, threshold=1.5, rate_hz=30.0, rollout_horizon=0.3, mode_params={"horizon": 3})
    paper = node_factory("paper", lib, threshold=1.9, rate_hz=60.0, rollout_horizon=0.5)
    assert paper.rollout_policy.dt == pytest.approx(1 / 60) and paper.rollout_policy.horizon == 0.5


def test_at_the_model_rate_nothing_is_rescaled(lib):
    rec = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf)
    assert rec.score_scale == 1.0 and rec.velocity_window == 5 and rec.rollout_policy.horizon == 3
    assert make_recognizer(lib, "paper", rate_hz=30.0).score_scale == 1.0


def test_scores_are_per_model_frame(lib):
    """At 4x the model's rate every lead-summed frame cost is scaled so a score keeps its meaning."""
    rec = make_recognizer(lib, "reanchored", horizon=3, threshold=math.inf, rate_hz=120.0)
    assert rec.rollout_policy.horizon == 12
    assert rec.score_scale == pytest.approx((30 / 120) * (3 / 12))
    last = make_recognizer(lib, "reanchored", horizon=3, leads="last", threshold=math.inf, rate_hz=120.0)
    assert last.score_scale == pytest.approx(30 / 120)
    assert make_recognizer(lib, "paper", rate_hz=60.0).score_scale == pytest.approx(0.5)


def test_calibration_at_another_rate_is_an_error(lib):
    with pytest.raises(ModeError, match="fitted at 30 Hz but the stream runs at 60 Hz"):
        make_recognizer(lib, "calibrated", calibration=noise_model(lib, rate_hz=30.0), rate_hz=60.0)
    with pytest.raises(ModeError, match="rate_hz must be a positive"):
        make_recognizer(lib, "reanchored", rate_hz=0.0)
    with pytest.raises(ModeError, match="rate_hz must be a positive"):
        make_recognizer(lib, "paper", rate_hz=float("nan"))


def test_rate_in_mode_params_is_an_error(lib):
    from dmp_recognition.ros.recognizer_node import UnknownModeError
    from dmp_recognition.ros.recognizer_node import make_recognizer as node_factory

    with pytest.raises(UnknownModeError, match="~rollout_rate_hz"):
        node_factory("reanchored", lib, rate_hz=60.0, mode_params={"horizon": 3, "rate_hz": 30.0})


def test_calibration_horizon_is_in_stream_frames(lib):
    """A calibration fitted at the stream's rate keeps its own horizon (its leads are stream frames)."""
    rec = make_recognizer(lib, "calibrated", calibration=noise_model(lib, H=6, rate_hz=60.0), rate_hz=60.0)
    assert rec.rollout_policy.horizon == 6 and rec.rollout_policy.dt == pytest.approx(1 / 60)
