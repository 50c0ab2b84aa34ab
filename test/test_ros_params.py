"""Recognizer node parameters (dmp_recognition.ros.params): config/recognizer.yaml, defaults, clear errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from dmp_recognition.ros.params import (
    ParameterError,
    RecognizerParams,
    check_model_folder,
    default_tree,
    load_params,
    package_root,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL = "test/data/model_reaching"


def shipped_text() -> str:
    return (ROOT / "config" / "recognizer.yaml").read_text()


def shipped() -> dict:
    return yaml.safe_load(shipped_text())


def documented() -> dict:
    """config/recognizer.yaml with every commented key line uncommented: the documented defaults."""
    lines = []
    for line in shipped_text().splitlines():
        m = re.match(r"^# ( *)([a-z_]+):(.*)$", line)
        if m:
            lines.append(f"{m.group(1)}{m.group(2)}:{m.group(3)}")
        elif not line.startswith("#"):
            lines.append(line)
    return yaml.safe_load("\n".join(lines))


def with_model(d: dict | None = None) -> dict:
    d = dict(d or {})
    d.setdefault("model_path", MODEL)
    return d


def test_shipped_config_carries_overrides_only_and_is_valid():
    raw = shipped()
    assert raw == {"model_path": ""}  # required at launch time; every other key takes the code default
    p = load_params(with_model({k: v for k, v in raw.items() if k != "model_path"}))
    assert p == RecognizerParams(model_path=MODEL)


def test_every_code_default_is_documented_in_the_yaml_with_its_value():
    doc = documented()
    tree = default_tree()
    assert set(doc) == set(tree)
    for key, value in tree.items():
        if key == "model_path":
            continue
        assert doc[key] == value, key
    assert load_params(with_model({k: v for k, v in doc.items() if k != "model_path"})) == RecognizerParams(
        model_path=MODEL
    )


def test_missing_model_path_is_a_clear_error():
    with pytest.raises(ParameterError, match=r"^~model_path is required"):
        load_params({})
    with pytest.raises(ParameterError, match=r"^~model_path is required"):
        load_params(shipped())


def test_model_path_resolution_and_check(tmp_path):
    p = load_params(with_model())
    assert p.model_folder == package_root() / MODEL
    assert check_model_folder(p) == p.model_folder
    with pytest.raises(ParameterError, match="no such folder"):
        check_model_folder(load_params({"model_path": str(tmp_path / "nope")}))
    with pytest.raises(ParameterError, match="no metadata.json"):
        check_model_folder(load_params({"model_path": str(tmp_path)}))


@pytest.mark.parametrize(
    "raw, match",
    [
        ({"upsylon": 2.0}, r"^~upsylon: unknown parameter .*rosparam delete <node>/upsylon"),
        ({"input": {"chanel": "X"}}, r"^~input/chanel: unknown parameter"),
        ({"upsilon": 0.5}, r"^~upsilon: must be >= 1 \(got 0.5\)$"),
        ({"upsilon": "high"}, r"^~upsilon: must be a number"),
        ({"upsilon": float("nan")}, r"^~upsilon: "),
        ({"rollout_horizon": 1e12}, r"^~rollout_horizon: must be <= 60 "),
        ({"rollout_rate_hz": 0}, r"^~rollout_rate_hz: must be > 0 "),
        ({"diagnostic_period": 0}, r"^~diagnostic_period: must be >= 0.01 "),
        ({"output": {"visualization_rate_hz": 1e9}}, r"^~output/visualization_rate_hz: must be <= 100 "),
        ({"output": {"visualization_rate_hz": 1e-12}}, r"^~output/visualization_rate_hz: must be >= 0.01 "),
        ({"segmentation": {"speed_threshold": 0.0}}, r"^~segmentation/speed_threshold: must be > 0 "),
        ({"segmentation": {"confirm_frames": 2.5}}, r"^~segmentation/confirm_frames: must be a whole number"),
        ({"segmentation": {"velocity_window": 1}}, r"^~segmentation/velocity_window: must be >= 2 "),
        ({"segmentation": {"max_episode_duration": 1e7}}, r"^~segmentation/max_episode_duration: "),
        ({"input": {"time_source": "wall"}}, r"^~input/time_source: must be 'auto', 'device' or 'host'"),
        ({"input": {"channel": ""}}, r"^~input/channel: must not be empty"),
        ({"input": {"status_channel": "VZ4000_FRAMES"}}, r"^~input/status_channel: must differ"),
        ({"input": {"queue_size": 0}}, r"^~input/queue_size: must be >= 1 "),
        ({"input": {"max_frame_gap": -1.0}}, r"^~input/max_frame_gap: "),
        ({"input": "x"}, r"^~input: "),
        ({"output": {"tf": "yes"}}, r"^~output/tf: must be true or false"),
        ({"output": {"tf": "false"}}, r"^~output/tf: must be true or false"),
        ({"output": {"stamp_source": "device"}}, r"^~output/stamp_source: must be 'host' or 'receive'"),
        ({"diagnostics": {"rate_tolerance": 1.5}}, r"^~diagnostics/rate_tolerance: must be <= 1 "),
        ({"gates": {"workspace_min": [0, 0]}}, r"^~gates/workspace_min: needs 3 values \(x, y, z\), metres$"),
        ({"gates": {"workspace_min": [0, 0, 3.0]}}, r"^~gates/workspace_max: must exceed"),
        ({"gates": {"max_speed": float("inf")}}, r"^~gates/max_speed: must be finite"),
        ({"markers": {"objects": []}}, r"^~markers/objects: must name at least one object"),
        ({"markers": {"objects": ["LO", "LO"]}}, r"twice"),
        ({"markers": {"objects": {"LO": "m", "RO": "m"}}}, r"same marker"),
        ({"markers": {"wrist": "LO"}}, r"^~markers/wrist: .*also an object marker"),
        ({"markers": {"wrist": "my wrist"}}, r"^~markers/wrist: must be a name without spaces"),
        ({"markers": "wrist"}, r"^~markers: "),
        ({"frames": {"world": "wrist"}}, r"^~frames/world: must differ"),
        ({"mode": ""}, r"^~mode: "),
        ({"mode_params": {"horizon": 3}}, r"^~mode_params: .*'paper' takes none"),
    ],
)
def test_invalid_parameters_name_the_parameter_on_one_line(raw, match):
    with pytest.raises(ParameterError, match=match) as info:
        load_params(with_model(raw))
    assert "\n" not in str(info.value)


def test_values_and_forms_accepted():
    p = load_params(
        with_model(
            {
                "upsilon": float("inf"),
                "markers": {"wrist": "w", "objects": {"LO": "lo_marker", "RO": "ro_marker"}},
                "segmentation": {"track_loss_reset": None, "confirm_frames": 4},
                "input": {
                    "lcm_url": " udpm://239.255.76.67:7777?ttl=0 ",
                    "object_hold": float("inf"),
                    "max_frame_gap": None,
                },
                "gates": {"workspace_min": [-2, -2, -1]},
                "output": {"tf": False},
                "diagnostic_period": 0.5,
            }
        )
    )
    assert p.upsilon == float("inf")
    assert p.objects == {"LO": "lo_marker", "RO": "ro_marker"}
    assert p.wrist_marker == "w"
    assert p.segmentation.track_loss_reset is None
    assert p.segmentation.confirm_frames == 4 and isinstance(p.segmentation.confirm_frames, int)
    assert p.input.lcm_url == "udpm://239.255.76.67:7777?ttl=0"
    assert p.input.max_frame_gap is None
    assert p.gates.workspace_min == (-2.0, -2.0, -1.0)
    assert p.output.tf is False
    assert load_params(with_model({"markers": {"objects": ["A"]}})).objects == {"A": "A"}
    # what roslaunch hands over for <param value="2"/>: an int where a float is expected
    assert load_params(with_model({"upsilon": 2, "input": {"expected_rate_hz": 120}})).upsilon == 2.0
