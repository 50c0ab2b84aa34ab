"""Driver configuration: the shipped YAML, calibration forms, overrides, clear errors."""

import numpy as np
import pytest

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
        ("wrist", (1, 1), "wrist"), ("LO", (1, 2), "object"), ("RO", (1, 3), "object")]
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

    d = parse_calibration({"quaternion_xyzw": Rotation.from_matrix(a.rotation).as_quat().tolist(),
                           "translation_m": t})
    for other in (b, c, d):
        np.testing.assert_allclose(other.matrix, a.matrix, atol=1e-12)
    p = np.array([[0.45, 0.17, 1.15], [0.1, -0.25, 0.95]])
    np.testing.assert_allclose(a.to_world(a.to_device(p)), p, atol=1e-12)
    np.testing.assert_allclose(a.to_device(p) * 1000, [[-170, -150, 1150], [250, -350, 1500]], atol=1e-9)


@pytest.mark.parametrize("cal,msg", [
    ({"rotation_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, "not a rotation"),
    ({"rotation_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, "not a rotation"),
    ({"matrix": np.eye(4).tolist(), "translation_m": [0, 0, 0]}, "remove translation_m"),
    ({"rotation_rpy_deg": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1]}, "only one"),
    ({"quaternion_xyzw": [0, 0, 0, 2]}, "unit norm"),
    ({"translation_m": [0, 0]}, "3 finite numbers"),
    ({"scale": 2}, "unknown key"),
])
def test_bad_calibration_is_a_clear_error(cal, msg):
    with pytest.raises(ConfigError, match=msg):
        parse_calibration(cal)


@pytest.mark.parametrize("d,msg", [
    ({"transprot": {}}, "unknown key"),
    ({"transport": {"kind": "usb"}}, "must be one of"),
    ({"transport": {"kind": "tcp"}, "framing": {"kind": "astrobee"}}, "needs datagrams"),
    ({"transport": {"udp": {"port": "x"}}}, "must be a number"),
    ({"transport": {"reconnect": {"initial_s": 1, "max_s": 0.5}}}, "max_s >= initial_s"),
    ({"markers": [{"name": "a", "tcm": 1, "led": 1}, {"name": "a", "tcm": 1, "led": 2}]}, "duplicate names"),
    ({"markers": [{"name": "a", "tcm": 1, "led": 1}, {"name": "b", "tcm": 1, "led": 1}]}, "duplicate"),
    ({"markers": [{"name": "a", "tcm": 1}]}, "missing 'led'"),
    ({"markers": [{"name": "a", "tcm": 1, "led": 1, "role": "hand"}]}, "must be one of"),
    ({"hygiene": {"half_updated": "maybe"}}, "must be one of"),
    ({"hygiene": {"drop_repeats": "yes"}}, "true or false"),
    ({"expected_rate_hz": 0}, "> 0"),
    ({"framing": {"ascii": {"extra_token": "first"}}}, "must be one of"),
])
def test_bad_config_is_a_clear_error(d, msg):
    with pytest.raises(ConfigError, match=msg):
        config_from_dict(d)


def test_load_config_errors_name_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("transport: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml.*invalid YAML"):
        load_config(p)
    p.write_text("lcm: {urll: x}\n")
    with pytest.raises(ConfigError, match="bad.yaml.*unknown key"):
        load_config(p)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_overrides_and_source_urls():
    cfg = load_config(overrides={**parse_source_url("tcp://10.0.0.5:12345"), "framing": {"kind": "ascii"},
                                 "lcm": {"url": "memq://"}})
    assert (cfg.transport.kind, cfg.transport.tcp_host, cfg.transport.tcp_port) == ("tcp", "10.0.0.5", 12345)
    assert cfg.lcm.url == "memq://" and cfg.markers  # the rest of the file is kept
    assert parse_source_url("udp://0.0.0.0:9091")["transport"]["udp"] == {"host": "0.0.0.0", "port": 9091}
    assert parse_source_url("/dev/ttyUSB1")["transport"] == {"kind": "serial", "serial": {"port": "/dev/ttyUSB1"}}
    assert parse_source_url("serial:///dev/ttyS0?baudrate=9600")["transport"]["serial"] == {
        "port": "/dev/ttyS0", "baudrate": 9600}
    assert parse_source_url("socket://localhost:7777")["transport"]["serial"]["port"] == "socket://localhost:7777"
    assert parse_source_url("loop://")["transport"]["kind"] == "serial"
    for bad in ("http://x", "tcp://hostonly", ""):
        with pytest.raises(ConfigError):
            parse_source_url(bad)
