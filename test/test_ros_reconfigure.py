"""dynamic_reconfigure of the recognizer (dmp_recognition.ros.recognizer_reconfigure) without ROS: what changes,
when (at once while idle, else at the end of the running episode), and what is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmp_recognition.recognition.episodes import IDLE
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.ros.recognizer_pipeline import RecognizerPipeline
from dmp_recognition.ros.recognizer_reconfigure import ReconfigureError, Reconfigurer, parse_mode_params
from dmp_recognition.testing import recognizer_testing as rt

T0_US = 1_700_000_000_000_000


@pytest.fixture(scope="module")
def stream(reaching_set):
    return rt.stream_frames(reaching_set.test[:6])


def make(reaching_model, **raw):
    pipe = RecognizerPipeline(
        load_params({"model_path": "models/reaching_paper", **raw}), reaching_model, make_recognizer
    )
    logs: list = []
    return pipe, Reconfigurer(pipe, logs.append), logs


def feed(pipe, rec, stream, k):
    f = stream[k]
    out = pipe.process(rt.frame_message(k, T0_US + int(f.device_time * 1e6), f.device_time, f.markers).encode())
    rec.apply_pending()
    return out


def request(rec, **changes):
    cfg = rec.current()
    cfg.update(changes)
    return rec.handle(cfg)


def test_current_values_are_the_node_parameters(reaching_model):
    _pipe, rec, _ = make(reaching_model, upsilon=2.2, segmentation={"speed_threshold": 0.07, "track_loss_reset": None})
    cur = rec.current()
    assert cur["upsilon"] == 2.2 and not cur["never_decide"] and cur["speed_threshold"] == 0.07
    assert cur["track_loss_reset"] == 0.0 and cur["mode_params"] == ""
    _pipe, rec, _ = make(reaching_model, upsilon=math.inf)
    assert rec.current()["never_decide"] is True


def test_segmentation_change_waits_for_the_end_of_the_episode(reaching_model, stream):
    pipe, rec, logs = make(reaching_model)
    k = 0
    while pipe.phase == IDLE:
        feed(pipe, rec, stream, k)
        k += 1
    request(rec, speed_threshold=0.08, rest_duration=0.5, max_episode_duration=4.0, track_loss_reset=0.0)
    assert rec.pending and pipe.runner.segmenter.speed_threshold == 0.05  # the running episode is untouched
    assert any("when the episode ends" in line for line in logs)
    while pipe.phase != IDLE:
        feed(pipe, rec, stream, k)
        k += 1
    assert not rec.pending
    seg = pipe.runner.segmenter
    assert (seg.speed_threshold, seg.rest_duration, pipe.runner.max_episode_duration) == (0.08, 0.5, 4.0)
    assert pipe.params.segmentation.track_loss_reset is None and rec.current()["speed_threshold"] == 0.08


def test_decisions_after_a_change_equal_the_offline_runner_with_the_new_values(reaching_model, stream):
    pipe, rec, _ = make(reaching_model)
    request(rec, speed_threshold=0.08, confirm_frames=4, velocity_window=7)  # idle: applied at once
    assert not rec.pending and pipe.runner.segmenter.velocity_window == 7
    outs = [feed(pipe, rec, stream, k) for k in range(len(stream))]
    got = [(o.episode, o.decision.t, o.decision.behaviour, o.decision.object) for o in outs if o.decision]
    expected = rt.offline_decisions(
        [(f.device_time, f.markers) for f in stream],
        reaching_model,
        make_recognizer,
        speed_threshold=0.08,
        confirm_frames=4,
        velocity_window=7,
    )
    assert len(got) >= 4 and got == expected


def test_threshold_goes_through_the_pipeline(reaching_model, stream):
    pipe, rec, _ = make(reaching_model)
    request(rec, upsilon=2.5)
    assert pipe.threshold == 2.5 and pipe.runner.recognizer.threshold == 2.5
    request(rec, never_decide=True)
    assert math.isinf(pipe.threshold) and rec.current()["never_decide"]
    k = 0
    while pipe.phase == IDLE:
        feed(pipe, rec, stream, k)
        k += 1
    request(rec, never_decide=False, upsilon=1.5)
    assert math.isinf(pipe.runner.recognizer.threshold) and rec.current()["upsilon"] == 1.5
    while pipe.phase != IDLE:
        feed(pipe, rec, stream, k)
        k += 1
    assert pipe.runner.recognizer.threshold == 1.5


def test_bad_mode_params_are_refused_and_shown_unchanged(reaching_model):
    pipe, rec, logs = make(reaching_model)
    shown = request(rec, mode_params="{horizon: 3}")  # paper mode takes none
    assert shown["mode_params"] == "" and pipe.params.mode_params == {} and "rejected" in logs[-1]
    for text, match in (("[1, 2]", "mapping"), ("{a: [", "YAML"), ("{threshold: 2}", "upsilon")):
        with pytest.raises(ReconfigureError, match=match):
            parse_mode_params(text, "reanchored")
    assert parse_mode_params("", "paper") == {}


def test_mode_params_are_checked_by_building_the_recognizer(reaching_model, stream):
    pipe, rec, logs = make(reaching_model, mode="reanchored", mode_params={"horizon": 3})
    shown = request(rec, mode_params="{horizon: -1}")
    assert shown["mode_params"] == "" and pipe.params.mode_params == {"horizon": 3} and "rejected" in logs[-1]
    request(rec, mode_params="{horizon: 4}")
    assert pipe.params.mode_params == {"horizon": 4} and rec.current()["mode_params"] == "{horizon: 4}"
    assert np.isfinite(pipe.threshold)


def test_a_threshold_set_through_the_service_survives_other_changes(reaching_model):
    """~set_threshold (the alias) changes Upsilon behind the server's back; a later request that leaves the
    server's upsilon as it was must not put the old value back."""
    pipe, rec, _ = make(reaching_model)
    shown = dict(rec.shown)
    pipe.set_threshold(3.0)  # the service
    shown["speed_threshold"] = 0.07  # e.g. rqt_reconfigure: another slider
    rec.handle(shown)
    assert pipe.threshold == 3.0 and pipe.runner.segmenter.speed_threshold == 0.07
    shown = dict(rec.shown, upsilon=2.0)  # the slider of upsilon itself: applied
    rec.handle(shown)
    assert pipe.threshold == 2.0
