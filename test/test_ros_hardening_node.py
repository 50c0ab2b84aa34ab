"""The recognizer node refuses bad or stale parameters at start-up with one line and exit code 2 (a private ROS
master on a free port), and its launch files clear the node's private namespace before loading their own."""

from __future__ import annotations

import os
import subprocess
import sys
import xmlrpc.client
from pathlib import Path

import pytest

from dmp_recognition.ros.params import load_params
from dmp_recognition.testing.mocap import unique_lcm_url
from dmp_recognition.testing.recognizer_testing import RosMaster

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "test" / "data" / "model_reaching")
START_TIMEOUT_S = 120  # generous: a loaded machine imports numpy/torch slowly


@pytest.mark.parametrize(
    "name, args", [("recognition.launch", ()), ("demo.launch", ()), ("replay.launch", ("log:=/tmp/x.lcmlog",))]
)
def test_launch_files_clear_the_recognizers_stale_parameters(name, args):
    import roslaunch.config
    import roslaunch.xmlloader

    cfg = roslaunch.config.ROSLaunchConfig()
    roslaunch.xmlloader.XmlLoader().load(str(ROOT / "launch" / name), cfg, argv=["roslaunch", *args], verbose=False)
    assert "/recognizer/" in cfg.clear_params


@pytest.fixture(scope="module")
def master():
    with RosMaster(timeout_s=30.0) as m:
        yield m


def start_node(master, params: dict) -> subprocess.CompletedProcess:
    proxy = xmlrpc.client.ServerProxy(master.uri)
    if proxy.hasParam("/test", "/recognizer")[2]:
        proxy.deleteParam("/test", "/recognizer")
    proxy.setParam("/test", "/recognizer", params)
    env = {**os.environ, "ROS_MASTER_URI": master.uri, "ROS_HOSTNAME": "127.0.0.1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "recognizer_node")],
        capture_output=True,
        text=True,
        env=env,
        timeout=START_TIMEOUT_S,
    )


@pytest.mark.parametrize(
    "bad, key",
    [
        ({"diagnostic_period": 0}, "~diagnostic_period"),
        ({"rollout_horizon": 1e12}, "~rollout_horizon"),
        ({"output": {"visualization_rate_hz": 1e9}}, "~output/visualization_rate_hz"),
        ({"upsylon": 2.0}, "~upsylon"),  # e.g. left on the master by an earlier launch
    ],
)
def test_bad_parameters_exit_2_with_one_line_naming_the_key(master, bad, key):
    params = {"model_path": MODEL, "input": {"lcm_url": unique_lcm_url()}, **bad}
    proc = start_node(master, params)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("recognizer: start-up error:")]
    assert len(lines) == 1 and f"start-up error: {key}: " in lines[0]
    assert "Traceback" not in proc.stderr


def test_a_corrupt_model_at_start_up_exits_2_with_the_reason(master, reaching_model, tmp_path):
    import json

    folder = reaching_model.save(tmp_path / "bad")
    meta = json.loads((folder / "metadata.json").read_text())
    meta["activation"] = "swish"
    (folder / "metadata.json").write_text(json.dumps(meta))
    proc = start_node(master, {"model_path": str(folder), "input": {"lcm_url": unique_lcm_url()}})
    assert proc.returncode == 2, proc.stderr
    assert "cannot load the model" in proc.stderr and "activation" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_node_writes_the_parameters_in_force_back_to_the_master(master):
    import signal
    import time

    proxy = xmlrpc.client.ServerProxy(master.uri)
    if proxy.hasParam("/test", "/recognizer")[2]:
        proxy.deleteParam("/test", "/recognizer")
    proxy.setParam(
        "/test",
        "/recognizer",
        {"model_path": MODEL, "upsilon": 2.5, "diagnostic_period": 2.0, "input": {"lcm_url": unique_lcm_url()}},
    )
    env = {**os.environ, "ROS_MASTER_URI": master.uri, "ROS_HOSTNAME": "127.0.0.1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "scripts" / "recognizer_node")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not proxy.hasParam("/test", "/recognizer/gates/workspace_max")[2]:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the node never wrote its parameters"
            time.sleep(0.2)
        tree = proxy.getParam("/test", "/recognizer")[2]
        assert tree["upsilon"] == 2.5 and tree["diagnostic_period"] == 2.0  # what the launch set is kept
        assert tree["input"]["channel"] == "VZ4000_FRAMES"  # defaults are visible
        assert tree["gates"]["workspace_min"] == [-1.0, -1.5, 0.0]
        assert load_params(tree).upsilon == 2.5  # and valid as they are
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
