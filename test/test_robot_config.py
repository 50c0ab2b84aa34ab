"""Robot configuration schema: config/icub.yaml, config/icub_yarp.yaml and config/reactions.yaml against the one
dataclass tree (types, ranges, defaults once in code), one-line errors naming the key, exit status 2 in the node."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from dmp_recognition import schema
from dmp_recognition.robot.clock import SimClock
from dmp_recognition.robot.config import build_controller, load_config, reactions_config, robot_config
from dmp_recognition.robot.config_schema import ReactionsConfig, RobotConfig, validate_reactions, validate_robot
from dmp_recognition.robot.errors import RobotConfigError

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


def _fields(cls) -> list:
    return [f.name for f in dataclasses.fields(cls)]


def test_shipped_robot_files_carry_overrides_only_and_document_every_key():
    raw = schema.load_yaml(CONFIG / "icub.yaml")
    assert raw == {}, "icub.yaml carries overrides only; the defaults are in RobotConfig"
    assert validate_robot(raw) == RobotConfig()
    text = (CONFIG / "icub.yaml").read_text()
    for name in _fields(RobotConfig):
        assert re.search(rf"^# {name}:", text, re.M), f"icub.yaml does not document {name}"
    for section in ("controller", "yarp", "ros", "safety", "command_log"):
        cls = type(getattr(RobotConfig(), section))
        for name in _fields(cls):
            assert re.search(rf"^#\s+{name}:", text, re.M) or f"{name}:" in text, f"{section}.{name} undocumented"
    yarp = validate_robot(schema.load_yaml(CONFIG / "icub_yarp.yaml"))
    assert yarp.backend == "yarp" and yarp.blinker.enabled is False


def test_shipped_reactions_validate_and_the_optional_sections_are_the_defaults():
    raw = schema.load_yaml(CONFIG / "reactions.yaml")
    assert set(raw) == {"postures", "counter_action", "sequence"}
    rx = validate_reactions(raw)
    assert rx.gaze.workspace.min == (-1.5, -1.0, -0.5) and rx.preemption == "preempt"
    text = (CONFIG / "reactions.yaml").read_text()
    for name in _fields(ReactionsConfig):
        assert re.search(rf"^#? ?{name}:", text, re.M), f"reactions.yaml does not document {name}"


@pytest.mark.parametrize(
    "override,key,reason",
    [
        ({"safety": {"margn_deg": 1.0}}, "safety.margn_deg", "unknown key"),
        ({"controller": {"start_armed": "no"}}, "controller.start_armed", "must be true or false"),
        ({"controller": {"tick_rate": "fast"}}, "controller.tick_rate", "must be a number"),
        ({"diagnostics_rate": 0}, "diagnostics_rate", "greater than 0"),
        ({"controller": {"watchdog_timeout": float("nan")}}, "controller.watchdog_timeout", "finite"),
        ({"parts": {"left_leg": {}}}, "parts.left_leg", "unknown key"),
        ({"parts": {"head": {"max_speed": "fast"}}}, "parts.head.max_speed", "must be a number"),
        (
            {"parts": {"head": {"joint_max_speed": {"neck_yaw": -1.0}}}},
            "parts.head.joint_max_speed.neck_yaw",
            "greater than 0",
        ),
        ({"yarp": {"timeout": "1"}}, "yarp.timeout", "must be a number"),
        ({"yarp": {"name_server": {"port": 99999}}}, "yarp.name_server.port", "less than or equal to 65535"),
        ({"yarp": {"emotions_reply": "maybe"}}, "yarp.emotions_reply", "'auto'"),
        ({"yarp": {"ports": {"torso": "/icub/torso/rpc:i"}}}, "yarp.ports.torso", "unknown key"),
        ({"blinker": {"min_interval": 9.0}}, "blinker.min_interval", "max_interval"),
        ({"backend": "telepathy"}, "backend", "'mock'"),
        ({"safety": {"envelope": {"head": {"neck_yaw": [10.0, -10.0]}}}}, "safety.envelope.head.neck_yaw", "lower"),
    ],
)
def test_robot_config_errors_are_one_line_naming_the_key(override, key, reason):
    with pytest.raises(RobotConfigError) as err:
        load_config(overrides=override)
    msg = str(err.value)
    assert msg.startswith(f"{key}: ") and reason in msg and "\n" not in msg, msg
    assert err.value.key == key


@pytest.mark.parametrize(
    "change,key",
    [
        (lambda r: r.update(preemtion="ignore"), "reactions.preemtion"),
        (lambda r: r.update(gaze={"workspace": {"min": [0, 0, 0], "max": [1, 1]}}), "reactions.gaze.workspace.max"),
        (
            lambda r: r.update(gaze={"workspace": {"min": [0.0, 0.0, 0.0], "max": [-1.0, 1.0, 1.0]}}),
            "reactions.gaze.workspace.min",
        ),
        (lambda r: r.update(blink={"closed": "X99"}), "reactions.blink.closed"),
        (lambda r: r["sequence"].append({"do": "hold"}), "reactions.sequence.8.duration"),
        (lambda r: r["sequence"][0].update(wiat=True), "reactions.sequence.0.wiat"),
        (lambda r: r["postures"]["arm_home"].update(duration="long"), "reactions.postures.arm_home.duration"),
        (lambda r: r.pop("sequence"), "reactions.sequence"),
    ],
)
def test_reaction_config_errors_name_the_key(change, key):
    r = schema.load_yaml(CONFIG / "reactions.yaml")
    change(r)
    with pytest.raises(RobotConfigError) as err:
        reactions_config(r)
    assert str(err.value).startswith(f"{key}: ") and "\n" not in str(err.value), str(err.value)


def test_a_typo_in_a_yaml_file_is_an_error_naming_the_key(tmp_path):
    f = tmp_path / "icub.yaml"
    f.write_text("safety:\n  margn_deg: 2.0\n")
    with pytest.raises(RobotConfigError, match=r"^safety\.margn_deg: unknown key"):
        load_config(f)
    f.write_text("controller: {start_armed: 'no'}\n")
    with pytest.raises(RobotConfigError, match=r"^controller\.start_armed: must be true or false \(got 'no'\)"):
        load_config(f)


def test_overrides_reach_the_controller():
    ctl = build_controller(
        load_config(
            overrides={"controller": {"input_timeout": 2.5, "start_armed": False}, "safety": {"margin_deg": 1.0}}
        ),
        SimClock(),
    )
    try:
        assert ctl.params.input_timeout == 2.5 and not ctl.armed and ctl.margin_deg == 1.0
        assert robot_config(load_config()).yarp.emotions_reply == "auto"
    finally:
        ctl.close()


def test_the_node_exits_2_with_one_line_on_a_config_error(tmp_path, capsys):
    pytest.importorskip("rospy")
    from dmp_recognition.ros.icub_controller import node_config

    bad = tmp_path / "overlay.yaml"
    bad.write_text("safety: {margn_deg: 1.0}\n")
    for params in (
        {"overlay_file": str(bad)},
        {"controller": {"start_armed": "no"}},
        {"controller": {"tick_rate": "x"}},
    ):
        with pytest.raises(SystemExit) as ex, schema.exit_on_config_error("icub_controller"):
            node_config(params)
        assert ex.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("icub_controller: error: ") and "\n" not in err, err
    cfg = node_config({"backend": "", "yarp": {"robot": ""}, "controller": {"start_armed": False}})
    assert robot_config(cfg).backend == "mock" and robot_config(cfg).yarp.robot == "/icub"
