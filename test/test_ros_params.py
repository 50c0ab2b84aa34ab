"""Recognizer node parameters (dmp_recognition.ros.params): config/recognizer.yaml, defaults, clear errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from dmp_recognition.ros.params import (
    ParameterError,
    RecognizerParams,
    check_model_folder,
    load_params,
    package_root,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL = "test/data/model_reaching"


def shipped() -> dict:
    return yaml.safe_load((ROOT / "config" / "recognizer.yaml").read_text())


def with_model(d: dict | None = None) -> dict:
    d = dict(d or {})
    d.setdefault("model_path", MODEL)
    return d


def test_shipped_config_is_valid_and_equals_code_defaults():
    raw = shipped()
    assert raw["model_path"] == ""  # required at launch time
    p = load_params(with_model({k: v for k, v in raw.items() if k != "model_path"}))
    defaults = RecognizerParams(model_path=MODEL)
    assert p == defaults, "config/recognizer.yaml and the dataclass defaults must agree"


def test_every_code_default_is_documented_in_the_yaml():
    raw = shipped()
    p = RecognizerParams(model_path=MODEL)
    for section in ("segmentation", "input", "frames", "output", "diagnostics"):
        fields = {f.name for f in dataclasses.fields(getattr(p, section))}
        assert fields == set(raw[section]), section


def test_missing_model_path_is_a_clear_error():
    with pytest.raises(ParameterError, match=r"~model_path is required"):
        load_params({})
    with pytest.raises(ParameterError, match=r"~model_path is required"):
        load_params(shipped())


def test_model_path_resolution_and_check(tmp_path):
    p = load_params(with_model())
    assert p.model_folder == package_root() / MODEL
    assert check_model_folder(p) == p.model_folder
    with pytest.raises(ParameterError, match="no such folder"):
        check_model_folder(load_params({"model_path": str(tmp_path / "nope")}))
    with pytest.raises(ParameterError, match="no metadata.json"):
        check_model_folder(load_params({"model_path": str(tmp_path)}))


@pytest.mark.parametrize("raw, match", [
    ({"upsylon": 2.0}, r"unknown parameter\(s\) ~upsylon"),
    ({"input": {"chanel": "X"}}, r"~input/chanel"),
    ({"upsilon": 0.5}, r"~upsilon must be >= 1"),
    ({"upsilon": "high"}, r"~upsilon must be a number"),
    ({"upsilon": float("nan")}, r"~upsilon must be finite"),
    ({"segmentation": {"speed_threshold": 0.0}}, r"~segmentation/speed_threshold must be > 0"),
    ({"segmentation": {"confirm_frames": 2.5}}, r"must be an integer"),
    ({"segmentation": {"velocity_window": 1}}, r"velocity_window must be >= 2"),
    ({"input": {"time_source": "wall"}}, r"~input/time_source must be one of auto, device, host"),
    ({"input": {"channel": ""}}, r"~input/channel must not be empty"),
    ({"input": {"status_channel": "VZ4000_FRAMES"}}, r"must differ"),
    ({"input": {"queue_size": 0}}, r"queue_size must be >= 1"),
    ({"output": {"tf": "yes"}}, r"~output/tf must be true or false"),
    ({"output": {"stamp_source": "device"}}, r"stamp_source must be one of host, receive"),
    ({"diagnostics": {"rate_tolerance": 1.5}}, r"rate_tolerance must be <= 1"),
    ({"markers": {"objects": []}}, r"at least one object"),
    ({"markers": {"objects": ["LO", "LO"]}}, r"twice"),
    ({"markers": {"objects": {"LO": "m", "RO": "m"}}}, r"same marker"),
    ({"markers": {"wrist": "LO"}}, r"also an object marker"),
    ({"markers": {"wrist": "my wrist"}}, r"without spaces"),
    ({"markers": "wrist"}, r"~markers must be a mapping"),
    ({"frames": {"world": "wrist"}}, r"must differ"),
    ({"mode": ""}, r"~mode must not be empty"),
])
def test_invalid_parameters_name_the_parameter(raw, match):
    with pytest.raises(ParameterError, match=match):
        load_params(with_model(raw))


def test_values_and_forms_accepted():
    p = load_params(with_model({
        "upsilon": float("inf"), "markers": {"wrist": "w", "objects": {"LO": "lo_marker", "RO": "ro_marker"}},
        "segmentation": {"track_loss_reset": None, "confirm_frames": 4.0},
        "input": {"lcm_url": " udpm://239.255.76.67:7777?ttl=0 ", "object_hold": float("inf")},
        "output": {"tf": "false"}, "diagnostic_period": 0.5}))
    assert p.upsilon == float("inf")
    assert p.objects == {"LO": "lo_marker", "RO": "ro_marker"}
    assert p.wrist_marker == "w"
    assert p.segmentation.track_loss_reset is None
    assert p.segmentation.confirm_frames == 4 and isinstance(p.segmentation.confirm_frames, int)
    assert p.input.lcm_url == "udpm://239.255.76.67:7777?ttl=0"
    assert p.output.tf is False
    assert load_params(with_model({"markers": {"objects": ["A"]}})).objects == {"A": "A"}
