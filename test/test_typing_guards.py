"""Inputs that used to fail late (a None deep inside, a wrong value accepted) are refused up front."""

from __future__ import annotations

import numpy as np
import pytest

from dmp_recognition import schema
from dmp_recognition.console.recording import RecordingError, append_trial
from dmp_recognition.datasets.trials import Trial
from dmp_recognition.mocap.errors import SimulatorError
from dmp_recognition.mocap.sim_timeline import Timeline
from dmp_recognition.robot.config_schema import GazeSection
from dmp_recognition.ros import recognizer_messages as rm
from dmp_recognition.ros.recognizer_pipeline import FrameOutput

RATE = 30.0


def test_an_unlabelled_trial_is_not_appended(tmp_path):
    t = np.arange(10) / RATE
    trial = Trial(t=t, hand=np.zeros((10, 3)), objects={"LO": np.ones(3)})
    folder = tmp_path / "trials"
    with pytest.raises(RecordingError, match="no behaviour/object label"):
        append_trial(folder, trial, RATE, ["LO"])
    assert not folder.exists()


@pytest.mark.parametrize("value", [2, 0.0, True, "1"])
def test_gaze_signs_other_than_plus_minus_one_are_refused(value):
    with pytest.raises(schema.ConfigError, match=r"^reactions\.gaze\.yaw_sign: "):
        schema.validate(GazeSection, {"yaw_sign": value}, where="reactions.gaze")


def test_gaze_signs_accept_plus_minus_one_as_floats():
    g = schema.validate(GazeSection, {"yaw_sign": -1, "pitch_sign": 1.0}, where="reactions.gaze")
    assert (g.yaw_sign, g.pitch_sign) == (-1.0, 1.0)
    assert isinstance(g.yaw_sign, float)


def test_an_empty_simulator_timeline_is_refused():
    with pytest.raises(SimulatorError, match="no trials"):
        Timeline([], ["wrist"], RATE, rest_s=1.0, transition_s=0.5, loop=True)


def test_message_builders_refuse_an_output_without_decision_or_frame():
    out = FrameOutput(frame=None, receive_time=0.0)
    with pytest.raises(ValueError, match="no decision"):
        rm.decision_msg(out, "paper")
    with pytest.raises(ValueError, match="no marker frame"):
        rm.marker_frame_msg(out)
