"""Driver configuration: the shipped YAML, calibration forms, overrides, clear errors."""

import numpy as np
import pytest

from dmp_recognition import schema
from dmp_recognition.mocap.config import (
    config_from_dict,
    default_config_path,
    load_config,
    parse_calibration,
    parse_source_url,
)
from dmp_recognition.mocap.errors import ConfigError


def test_shipped_config_loads_and_names_markers():
    cfg = load_config()
    assert default_config_path().is_file()
    assert cfg.transport.kind == "udp" and cfg.transport.udp_port == 9090
    assert cfg.framing.kind == "astrobee" and cfg.scale_to_m == 0.001
    assert [(m.name, m.key, m.role) for m in cfg.markers] == [
        ("wrist", (1, 1), "wrist"),
        ("LO", (1, 2), "object"),
        ("RO", (1, 3), "object"),
    ]
    assert cfg.wrist.name == "wrist"
    assert cfg.lcm.frames_channel == "VZ4000_FRAMES" and cfg.lcm.status_channel == "VZ4000_STATUS"
    assert cfg.lcm.url is None and cfg.lcm.status_rate_hz == 1.0
    R = cfg.calibration.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    # device depth axis points back at the actor: world -x
    np.testing.assert_allclose(R @ [0, 0, 1], [-1, 0, 0], atol=1e-12)


def test_calibration_forms_agree_and_invert():
    t = [1.6, 0.0, 1.3]
    a = parse_calibration({"rotation_rpy_deg": [90, 0, -90], "translation_m": t})
    b = parse_calibration({"rotation_matrix": a.rotation.tolist(), "translation_m": t})
    c = parse_calibration({"matrix": a.matrix.tolist()})
    from scipy.spatial.transform import Rotation

    d = parse_calibration({"quaternion_xyzw": Rotation.from_matrix(a.rotation).as_quat().tolist(), "translation_m": t})
    for other in (b, c, d):
        np.testing.assert_allclose(other.matrix, a.matrix, atol=1e-12)
    p = np.array([[0.45, 0.17, 1.15], [0.1, -0.25, 0.95]])
    np.testing.assert_allclose(a.to_world(a.to_device(p)), p, atol=1e-12)
    np.testing.assert_allclose(a.to_device(p) * 1000, [[-170, -150, 1150], [250, -350, 1500]], atol=1e-9)


@pytest.mark.parametrize(
    "cal,msg",
    [
        ({"rotation_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, "not a rotation"),
        ({"rotation_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, "not a rotation"),
        ({"matrix": np.eye(4).tolist(), "translation_m": [0, 0, 0]}, "remove translation_m"),
        ({"rotation_rpy_deg": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1]}, "only one"),
        ({"quaternion_xyzw": [0, 0, 0, 2]}, "unit norm"),
        ({"translation_m": [0, 0]}, r"calibration\.translation_m: needs 3 values"),
        ({"translation_m": [0, 0, float("nan")]}, r"calibration\.translation_m\.2: .*finite"),
        ({"scale": 2}, r"calibration\.scale: unknown key"),
    ],
)
def test_bad_calibration_is_a_clear_error(cal, msg):
    with pytest.raises(ConfigError, match=msg):
        parse_calibration(cal)


@pytest.mark.parametrize(
    "d,msg",
    [
        ({"transprot": {}}, "^transprot: unknown key"),
        ({"transport": {"kind": "usb"}}, r"^transport\.kind: Input should be 'udp', 'tcp' or 'serial'"),
        ({"transport": {"kind": "tcp"}, "framing": {"kind": "astrobee"}}, r"^framing\.kind: astrobee needs datagrams"),
        ({"transport": {"udp": {"port": "x"}}}, r"^transport\.udp\.port: must be a number"),
        ({"transport": {"udp": {"port": 99999}}}, r"^transport\.udp\.port: .*less than or equal to 65535"),
        (
            {"transport": {"reconnect": {"initial_s": 1, "max_s": 0.5}}},
            r"^transport\.reconnect\.max_s: must be >= initial_s",
        ),
        (
            {"markers": [{"name": "a", "tcm": 1, "led": 1}, {"name": "a", "tcm": 1, "led": 2}]},
            "^markers: duplicate names",
        ),
        ({"markers": [{"name": "a", "tcm": 1, "led": 1}, {"name": "b", "tcm": 1, "led": 1}]}, "^markers: duplicate"),
        ({"markers": [{"name": "a", "tcm": 1}]}, r"^markers\.0\.led: missing"),
        ({"markers": [{"name": "a b", "tcm": 1, "led": 1}]}, r"^markers\.0\.name: "),
        ({"markers": [{"name": "a", "tcm": 1, "led": 1, "role": "hand"}]}, r"^markers\.0\.role: Input should be"),
        ({"hygiene": {"half_updated": "maybe"}}, r"^hygiene\.half_updated: Input should be 'drop' or 'off'"),
        ({"hygiene": {"drop_repeats": "yes"}}, r"^hygiene\.drop_repeats: must be true or false"),
        ({"hygiene": {"time_gate": {"confirm_frames": 0}}}, r"^hygiene\.time_gate\.confirm_frames: "),
        ({"expected_rate_hz": 0}, "^expected_rate_hz: Input should be greater than 0"),
        ({"expected_rate_hz": float("inf")}, "^expected_rate_hz: .*finite"),
        ({"lcm": {"status_rate_hz": 0}}, r"^lcm\.status_rate_hz: Input should be greater than 0"),
        ({"framing": {"ascii": {"extra_token": "first"}}}, r"^framing\.ascii\.extra_token: Input should be"),
    ],
)
def test_bad_config_is_a_clear_error(d, msg):
    with pytest.raises(ConfigError, match=msg) as info:
        config_from_dict(d)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, schema.ConfigError)  # CLIs turn it into "prog: error: ..." and exit 2


def test_load_config_errors_name_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("transport: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML at line 2"):
        load_config(p)
    p.write_text("lcm: {urll: x}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: lcm\.urll: unknown key"):
        load_config(p)
    with pytest.raises(ConfigError, match="missing.yaml: no such file"):
        load_config(tmp_path / "missing.yaml")


def test_overrides_and_source_urls():
    cfg = load_config(
        overrides={**parse_source_url("tcp://10.0.0.5:12345"), "framing": {"kind": "ascii"}, "lcm": {"url": "memq://"}}
    )
    assert (cfg.transport.kind, cfg.transport.tcp_host, cfg.transport.tcp_port) == ("tcp", "10.0.0.5", 12345)
    assert cfg.lcm.url == "memq://" and cfg.markers  # the rest of the file is kept
    assert parse_source_url("udp://0.0.0.0:9091")["transport"]["udp"] == {"host": "0.0.0.0", "port": 9091}
    assert parse_source_url("/dev/ttyUSB1")["transport"] == {"kind": "serial", "serial": {"port": "/dev/ttyUSB1"}}
    assert parse_source_url("serial:///dev/ttyS0?baudrate=9600")["transport"]["serial"] == {
        "port": "/dev/ttyS0",
        "baudrate": 9600,
    }
    assert parse_source_url("socket://localhost:7777")["transport"]["serial"]["port"] == "socket://localhost:7777"
    assert parse_source_url("loop://")["transport"]["kind"] == "serial"
    for bad in (
        "http://x",
        "tcp://hostonly",
        "",
        "udp://127.0.0.1:99999",
        "udp://127.0.0.1:0",
        "udp://:9090",
        "tcp://127.0.0.1:port",
    ):
        with pytest.raises(ConfigError, match="^--source: "):
            parse_source_url(bad)


def test_defaults_live_in_the_schema_and_the_shipped_file_only_overrides():
    from dmp_recognition.mocap.config import Vz4000File

    data = schema.load_yaml(default_config_path())
    assert set(data) == {"markers", "calibration"}
    cfg = load_config()
    assert schema.to_dict(cfg.file)["transport"] == schema.to_dict(Vz4000File())["transport"]
    assert cfg.transport.read_timeout_s == Vz4000File().transport.read_timeout_s


@pytest.mark.parametrize(
    "argv, key",
    [
        (["--source", "udp://127.0.0.1:99999"], "--source"),
        (["--source", "bogus://x"], "--source"),
        (["--rate", "nan"], "expected_rate_hz"),
        (["--rate", "-5"], "expected_rate_hz"),
        (["--status-interval", "-1"], "status.stdout_interval_s"),
        (["--framing", "astrobee", "--source", "tcp://127.0.0.1:5"], "framing.kind"),
    ],
)
def test_driver_cli_config_errors_are_one_line_and_exit_2(argv, key, capsys):
    from dmp_recognition.mocap.driver import main

    with pytest.raises(SystemExit) as info:
        main([*argv, "--duration", "0.1", "--lcm-url", "memq://"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vz4000_driver: error: ") and key in err and "\n" not in err and "Traceback" not in err


def test_driver_print_config_shows_the_effective_values(capsys):
    import yaml

    from dmp_recognition.mocap.driver import main

    assert main(["--print-config", "--rate", "120"]) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["expected_rate_hz"] == 120.0 and [m["name"] for m in printed["markers"]] == ["wrist", "LO", "RO"]
    assert config_from_dict(printed).transport.udp_port == 9090  # what it prints is a valid configuration
