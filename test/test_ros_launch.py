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
            parts = key[len(ns) + 2 :].split("/")
            for part in parts[:-1]:
                d = d.setdefault(part, {})
            d[parts[-1]] = p.value
    return out


@pytest.mark.parametrize(
    "name, args", [("recognition.launch", ()), ("demo.launch", ()), ("replay.launch", ("log:=/tmp/x.lcmlog",))]
)
def test_recognizer_parameters_of_every_launch_file_are_valid(name, args):
    cfg = load(name, *args)
    p = load_params(private(cfg, "recognizer"))
    assert p.model_folder.is_dir() and p.mode == "paper" and p.upsilon == 1.9


def test_recognition_launch_machines_and_commands():
    cfg = load(
        "recognition.launch",
        "mocap_host:=mocap-pc",
        "robot_host:=icub-pc",
        "ssh_user:=lab",
        "source:=tcp://10.0.0.5:12345",
        "framing:=ascii",
        "lcm_url:=udpm://239.255.76.67:7667?ttl=1",
        "robot_backend:=yarp",
    )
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
    solo = load("recognition.launch", "driver:=false", "controller:=false", "signal_topics:=false")
    assert [n.name for n in solo.nodes if not n.name.startswith("launch_args_check")] == ["recognizer", "robot_root_tf"]
    assert node(solo, "robot_root_tf").machine_name == "operator"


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


# ---------------------------------------------------------------- inspection, documentation, typos, ROS input
OWN_LAUNCH_FILES = (
    "demo.launch",
    "demo_replay.launch",
    "recognition.launch",
    "replay.launch",
    "replay_bag.launch",
    "inspection.launch",
)


@pytest.mark.parametrize("name", OWN_LAUNCH_FILES)
def test_every_launch_argument_is_documented(name):
    import xml.etree.ElementTree as ET

    root = ET.parse(LAUNCH / name).getroot()
    undocumented = [a.get("name") for a in root.findall("arg") if not (a.get("doc") or "").strip()]
    assert not undocumented


def test_launch_argument_typos_are_found_on_the_roslaunch_command_line():
    from dmp_recognition.ros.bridge_launch_args import command_args, unknown_args

    demo = str(LAUNCH / "demo.launch")
    cmd = ["/usr/bin/python3", "/usr/bin/roslaunch", "dmp_recognition", "demo.launch", "upsilom:=2.5", "speed:=2"]
    assert unknown_args(cmd, demo) == [("upsilom", ["upsilon"])]
    assert unknown_args(cmd[:4] + ["upsilon:=2.5"], demo) == []
    # other launch files, rostest, or not roslaunch at all: not this file's command line
    assert (
        command_args(["/usr/bin/python3", "/usr/bin/roslaunch", "dmp_recognition", "replay.launch", "x:=1"], demo)
        is None
    )
    assert command_args(["/usr/bin/python3", "/usr/bin/rostest", "t.test", "x:=1"], demo) is None
    assert command_args(["bash"], demo) is None


def test_a_launch_argument_typo_stops_roslaunch(tmp_path):
    """roslaunch itself ignores an undeclared argument; the package's launch files stop with one line."""
    import os
    import shutil
    import subprocess

    if shutil.which("roslaunch") is None:
        pytest.skip("roslaunch not installed")
    from dmp_recognition.local_ports import free_port

    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_HOME=str(tmp_path))
    r = subprocess.run(
        [
            "roslaunch",
            "-p",
            str(port),
            str(LAUNCH / "replay_bag.launch"),
            "bag:=/none.bag",
            "play:=false",
            "inspection:=false",
            "upsilom:=2.5",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = r.stdout + r.stderr
    # run() returning (not its timeout) is roslaunch stopping; its own shutdown message is not checked: roslaunch
    # 1.16 sometimes dies in its signal handling on the way out (KeyError in pmon's reacquire_signals)
    assert "replay_bag.launch: error: unknown launch argument(s): upsilom (did you mean upsilon?)" in out
    assert r.returncode != 0 or "shutting down" in out.lower()


def test_inspection_nodes_rviz_and_aggregator():
    cfg = load("demo.launch", "rviz:=true", "aggregator:=true")
    rviz = node(cfg, "rviz")
    assert rviz.package == "rviz" and rviz.args.split()[-1].endswith("config/recognition.rviz")
    agg = node(cfg, "diagnostic_aggregator")
    assert agg.package == "diagnostic_aggregator"
    assert cfg.params["/diagnostic_aggregator/analyzers/recognition/path"].value == "Recognition"
    tf = shlex.split(node(cfg, "robot_root_tf").args)
    assert tf[0] == "dmp_recognition.ros.bridge_static_tf" and tf[tf.index("--config") + 1].endswith("icub.yaml")
    plain = load("demo.launch")
    assert {n.name for n in plain.nodes} >= {"robot_root_tf", "signal_topics"}
    assert not {"rviz", "diagnostic_aggregator"} & {n.name for n in plain.nodes}


def test_rviz_layout_shows_the_recognizer_markers_and_tf():
    import yaml

    layout = yaml.safe_load((ROOT / "config" / "recognition.rviz").read_text())
    vm = layout["Visualization Manager"]
    displays = {d["Class"]: d for d in vm["Displays"]}
    assert vm["Global Options"]["Fixed Frame"] == "world"
    assert displays["rviz/MarkerArray"]["Marker Topic"] == "/recognizer/visualization"
    assert set(displays["rviz/MarkerArray"]["Namespaces"]) == {
        "observed",
        "hypotheses",
        "hypothesis_labels",
        "objects",
        "object_labels",
    }
    assert "rviz/TF" in displays


def test_analyzers_cover_every_status_of_the_stack():
    import yaml

    cfg = yaml.safe_load((ROOT / "config" / "analyzers.yaml").read_text())
    prefixes = []

    def walk(d):
        for a in d.get("analyzers", {}).values():
            prefixes.extend(a.get("startswith", []))
            walk(a)

    walk(cfg)
    for status in (
        "recognizer: input",
        "recognizer: latency",
        "recognizer: markers",
        "recognizer: episodes",
        "recognizer: driver",
        "icub_controller: safety",
    ):
        assert sum(status.startswith(p) for p in prefixes) == 1, status


def test_robot_root_static_transform_from_the_icub_config(tmp_path):
    pytest.importorskip("geometry_msgs")
    from dmp_recognition.ros.bridge_static_tf import root_transform

    t = root_transform(str(ROOT / "config" / "icub.yaml"))
    assert (t.header.frame_id, t.child_frame_id) == ("world", "robot_root")
    tr, q = t.transform.translation, t.transform.rotation
    assert (tr.x, tr.y, tr.z) == (0.95, 0.0, 0.85) and (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("root_in_world: {position: [1, 2]}\n")
    with pytest.raises(ValueError, match="needs 3 values"):
        root_transform(str(bad))
    yawed = tmp_path / "yaw.yaml"
    yawed.write_text("root_in_world: {position: [0, 0, 0], rpy_deg: [0, 0, 180]}\n")
    q = root_transform(str(yawed)).transform.rotation
    assert abs(abs(q.z) - 1.0) < 1e-12


def test_signal_topics_are_named_after_the_hypotheses():
    from types import SimpleNamespace

    from dmp_recognition.ros.bridge_signals import SignalSplitter, topic_name

    sent: dict = {}

    class Pub:
        def __init__(self, topic):
            self.topic = topic

        def publish(self, v):
            sent.setdefault(self.topic, []).append(v)

    sp = SignalSplitter("/recognizer/signal/", Pub)
    msg = SimpleNamespace(behaviours=["R", "L"], objects=["LO", "RO"], signals=[0.7, 0.3])
    assert sp.on_signals(msg) == 2 and sp.on_signals(SimpleNamespace(behaviours=[], objects=[], signals=[])) == 0
    assert sent == {"/recognizer/signal/R_LO": [0.7], "/recognizer/signal/L_RO": [0.3]}
    assert topic_name("/s", "reach-1", "obj 2") == "/s/reach_1_obj_2" and topic_name("/s", "1", "x") == "/s/h_1_x"


def test_ros_input_is_a_relative_remappable_topic():
    cfg = load("recognition.launch", "input_source:=ros", "input_topic:=/other/marker_frames")
    rec = private(cfg, "recognizer")
    assert rec["input"]["source"] == "ros" and load_params(rec).input.topic == "marker_frames"
    assert ["marker_frames", "/other/marker_frames"] in [list(r) for r in node(cfg, "recognizer").remap_args]
    bag = load("replay_bag.launch", "bag:=/data/s.bag", "speed:=2")
    assert private(bag, "recognizer")["input"]["source"] == "ros"
    assert ["marker_frames", "/recorded/marker_frames"] in [list(r) for r in node(bag, "recognizer").remap_args]
    args = shlex.split(node(bag, "bag_replay").args)
    assert args[:2] == ["dmp_recognition.ros.bridge_bagplay", "/data/s.bag"]
    assert args[args.index("--remap") + 1] == "/recognizer/marker_frames=/recorded/marker_frames"
