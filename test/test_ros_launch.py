"""The recognizer's launch files parse, pass valid parameters to the node, wire the right commands and place the
nodes on the machines given (roslaunch's loader, no master, no ssh)."""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest

from dmp_recognition.ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch"


def load(name: str, *args: str):
    import roslaunch.config
    import roslaunch.xmlloader

    cfg = roslaunch.config.ROSLaunchConfig()
    roslaunch.xmlloader.XmlLoader().load(str(LAUNCH / name), cfg, argv=["roslaunch", *args], verbose=False)
    return cfg


def node(cfg, name: str):
    return next(n for n in cfg.nodes if n.name == name)


def private(cfg, ns: str) -> dict:
    """Nested dict of the parameters under ``/ns/``."""
    out: dict = {}
    for key, p in cfg.params.items():
        if key.startswith(f"/{ns}/"):
            d = out
            parts = key[len(ns) + 2:].split("/")
            for part in parts[:-1]:
                d = d.setdefault(part, {})
            d[parts[-1]] = p.value
    return out


@pytest.mark.parametrize("name, args", [("recognition.launch", ()), ("demo.launch", ()),
                                        ("replay.launch", ("log:=/tmp/x.lcmlog",))])
def test_recognizer_parameters_of_every_launch_file_are_valid(name, args):
    cfg = load(name, *args)
    p = load_params(private(cfg, "recognizer"))
    assert p.model_folder.is_dir() and p.mode == "paper" and p.upsilon == 1.9


def test_recognition_launch_machines_and_commands():
    cfg = load("recognition.launch", "mocap_host:=mocap-pc", "robot_host:=icub-pc", "ssh_user:=lab",
               "source:=tcp://10.0.0.5:12345", "framing:=ascii", "lcm_url:=udpm://239.255.76.67:7667?ttl=1",
               "robot_backend:=yarp")
    assert cfg.machines["mocap"].address == "mocap-pc" and cfg.machines["mocap"].user == "lab"
    assert cfg.machines["robot"].address == "icub-pc"
    assert Path(cfg.machines["mocap"].env_loader).name == "bridge_env_loader.py"
    assert node(cfg, "vz4000_driver").machine_name == "mocap"
    assert node(cfg, "recognizer").machine_name == "recognition"
    assert node(cfg, "icub_controller").machine_name == "robot"
    args = shlex.split(node(cfg, "vz4000_driver").args)
    assert args[0] == "dmp_recognition.mocap.driver"
    assert args[args.index("--source") + 1] == "tcp://10.0.0.5:12345"
    assert args[args.index("--framing") + 1] == "ascii"
    assert args[args.index("--lcm-url") + 1] == "udpm://239.255.76.67:7667?ttl=1"
    assert private(cfg, "recognizer")["input"]["lcm_url"] == "udpm://239.255.76.67:7667?ttl=1"
    assert cfg.params["/icub_controller/backend"].value == "yarp"
    assert cfg.params["/icub_controller/overlay_file"].value.endswith("config/icub_yarp.yaml")
    assert cfg.params["/icub_controller/decision_topic"].value == "/recognizer/decision"
    solo = load("recognition.launch", "driver:=false", "controller:=false")
    assert [n.name for n in solo.nodes] == ["recognizer"]


def test_demo_launch_uses_a_private_url_and_a_pty():
    cfg = load("demo.launch", "speed:=2.0")
    url = private(cfg, "recognizer")["input"]["lcm_url"]
    assert url.startswith("udpm://239.255.76.67:") and url.endswith("?ttl=0") and ":7667?" not in url
    sim = shlex.split(node(cfg, "vz4000_sim").args)
    drv = shlex.split(node(cfg, "vz4000_driver").args)
    pty = sim[sim.index("--link") + 1]
    assert sim[0] == "dmp_recognition.ros.bridge_demo" and sim[sim.index("--mode") + 1] == "pty"
    assert sim[sim.index("--events-lcm-url") + 1] == url and "--loop" in sim
    assert drv[drv.index("--source") + 1] == f"serial://{pty}" and drv[drv.index("--lcm-url") + 1] == url
    assert private(cfg, "recognizer")["input"]["expected_rate_hz"] == 60.0
    assert cfg.params["/icub_controller/backend"].value == "mock"
    other = private(load("demo.launch"), "recognizer")["input"]["lcm_url"]
    assert other != url, "every launch draws its own port"


def test_replay_launch_player():
    cfg = load("replay.launch", "log:=/data/run.lcmlog", "speed:=4", "wait_for:=/recognizer/reset,/t/ready")
    args = shlex.split(node(cfg, "lcm_replay").args)
    assert args[:2] == ["dmp_recognition.ros.bridge_logplayer", "/data/run.lcmlog"]
    assert args[args.index("--lcm-url") + 1] == private(cfg, "recognizer")["input"]["lcm_url"]
    assert args[args.index("--speed") + 1] == "4"
    assert [args[i + 1] for i, a in enumerate(args) if a == "--wait-for"] == ["/recognizer/reset", "/t/ready"]
    rec = private(cfg, "recognizer")
    assert rec["output"]["stamp_source"] == "receive" and rec["diagnostics"]["check_input_latency"] is False
    assert rec["input"]["expected_rate_hz"] == 120.0
