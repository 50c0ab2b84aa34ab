"""~load_model with a bad model answers failure with the reason and the node keeps its old model; a bad model at
start-up is a one-line start-up error (dmp_recognition.ros.recognizer_node, without a ROS master)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import StartupError, build_pipeline, load_model_request
from dmp_recognition.testing import recognizer_testing as rt

MODEL = "test/data/model_reaching"
T0_US = 1_700_000_000_000_000


def bad_copy(reaching_model, tmp_path, **changes):
    folder = reaching_model.save(tmp_path / "bad")
    meta = json.loads((folder / "metadata.json").read_text())
    meta.update(changes)
    (folder / "metadata.json").write_text(json.dumps(meta))
    return folder


@pytest.mark.parametrize(
    "changes, reason",
    [
        ({"activation": "swish"}, "activation"),
        ({"K": 0.0}, "K: "),
        ({"D": -1e300}, "D: "),
        ({"hidden": [-1]}, "hidden.0"),
        ({"hyperparameters": {"learning_rate": "fast"}}, "learning_rate"),
    ],
)
def test_load_model_refuses_a_bad_model_and_keeps_the_old_one(reaching_model, reaching_set, tmp_path, changes, reason):
    pipe = build_pipeline(load_params({"model_path": MODEL}))
    old = pipe.library
    ok, applied, message, behaviours = load_model_request(pipe, str(bad_copy(reaching_model, tmp_path, **changes)))
    assert not ok and not applied and behaviours == []
    assert reason in message and "\n" not in message
    assert pipe.library is old and pipe.model_path.endswith("model_reaching")
    frames = rt.stream_frames(reaching_set.test[:2])
    outs = [
        pipe.process(rt.frame_message(k, T0_US + k * 33_333, f.device_time, f.markers).encode())
        for k, f in enumerate(frames)
    ]
    assert any(o.decision is not None for o in outs)  # still recognizing with the old model


def test_load_model_missing_folder_and_success(reaching_model, tmp_path):
    pipe = build_pipeline(load_params({"model_path": MODEL}))
    ok, _applied, message, _b = load_model_request(pipe, str(tmp_path / "nope"))
    assert not ok and "does not exist" in message
    good = reaching_model.save(tmp_path / "good")
    ok, applied, message, behaviours = load_model_request(pipe, str(good))
    assert ok and applied and behaviours == ["R", "D", "L"] and pipe.model_path == str(good)


def test_a_bad_model_at_start_up_is_a_startup_error(reaching_model, tmp_path):
    folder = bad_copy(reaching_model, tmp_path, K=float("nan"))
    with pytest.raises(StartupError, match=r"cannot load the model .*K: ") as info:
        build_pipeline(load_params({"model_path": str(folder)}))
    assert "\n" not in str(info.value)


DEPLOYED = "models/reaching_deployed"


def test_load_model_of_a_deployed_folder_brings_its_configuration():
    """A deployed folder through ~load_model runs its own configuration (mode, Upsilon, parameters, model files),
    as it does at start-up; a node in paper mode takes the folder's paper library only."""
    from dmp_recognition.recognition.deployment import Deployment

    conf = Deployment.load(DEPLOYED).node_parameters("deployed")
    pipe = build_pipeline(load_params({"model_path": MODEL, "mode": "reanchored", "mode_params": {"horizon": 5}}))
    ok, applied, message, behaviours = load_model_request(pipe, DEPLOYED)
    assert ok and applied, message
    assert f"mode {conf['mode']}" in message and behaviours == ["R", "D", "L"]
    assert pipe.params.mode == conf["mode"] and pipe.threshold == conf["upsilon"]
    assert pipe.params.mode_params == conf["mode_params"] and pipe.model_path == conf["model_path"]
    assert (
        type(pipe.runner.recognizer).__name__
        == type(build_pipeline(load_params({"model_path": DEPLOYED})).runner.recognizer).__name__
    )

    paper = build_pipeline(load_params({"model_path": MODEL}))
    ok, applied, message, _b = load_model_request(paper, DEPLOYED)
    paper_conf = Deployment.load(DEPLOYED).node_parameters("paper")
    assert ok and paper.params.mode == "paper" and paper.threshold == 1.9
    assert paper.model_path == paper_conf["model_path"]


def test_load_model_keeps_the_during_motion_reject_of_a_fused_reject_node():
    """A node running the folder's reject configuration (``~mode: fused_reject``) that reloads a deployed folder
    takes that folder's reject configuration (curve, hold, threshold), not its deployed fused one."""
    from dmp_recognition.recognition.cumulative_reject import FusedRejectRecognizer
    from dmp_recognition.recognition.deployment import Deployment

    conf = Deployment.load(DEPLOYED).node_parameters("reject")
    pipe = build_pipeline(load_params({"model_path": DEPLOYED, "mode": "fused_reject"}))
    assert isinstance(pipe.runner.recognizer, FusedRejectRecognizer)
    assert pipe.params.mode_params == conf["mode_params"] and pipe.threshold == conf["upsilon"]
    ok, applied, message, _b = load_model_request(pipe, DEPLOYED)
    assert ok and applied, message
    assert "mode fused_reject" in message and pipe.params.mode_params == conf["mode_params"]
    assert isinstance(pipe.runner.recognizer, FusedRejectRecognizer)


def test_a_deployed_configuration_waits_for_the_episode_end(reaching_set):
    """Loaded during an episode, the deployed configuration applies when the episode ends, never half-way."""
    pipe = build_pipeline(load_params({"model_path": MODEL, "mode": "reanchored"}))
    frames = rt.stream_frames(reaching_set.test[:1])
    k = 0
    while pipe.phase == "idle":
        pipe.process(rt.frame_message(k, T0_US + k * 33_333, frames[k].device_time, frames[k].markers).encode())
        k += 1
    ok, applied, _message, _b = load_model_request(pipe, DEPLOYED)
    assert ok and not applied and pipe.params.mode == "reanchored" and pipe.pending_change
    for j in range(k, len(frames)):
        f = frames[j]
        pipe.process(rt.frame_message(j, T0_US + j * 33_333, f.device_time, f.markers).encode())
    assert pipe.phase == "idle" and not pipe.pending_change
    assert pipe.model_path.startswith(str(Path(DEPLOYED).resolve())) and pipe.threshold != 1.9
