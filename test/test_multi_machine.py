"""Two machines for real, on one host: two network namespaces joined by a veth pair on a private /30.

"mocap" (10.213.57.1): VZ4000 simulator + driver + recognizer (launch/demo.launch robot:=false), LCM with ttl=1;
"robot" (10.213.57.2): the ROS master and the iCub controller (mock). ROS_IP / ROS_MASTER_URI as a lab sets
them. Checked on the robot side: decisions arrive over TCPROS, the controller reacts, ``rostopic hz`` of the
recognizer's signals equals the input rate, and the driver's LCM frames reach the robot machine (multicast,
ttl 1). Skipped when network namespaces cannot be created (not root, no ``ip``, no CAP_NET_ADMIN).

The figures (rate, LCM frames) are printed; ``pytest -s test/test_multi_machine.py`` shows them.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NET = "10.213.57"  # private /30: .1 mocap machine, .2 robot machine
MOCAP_IP, ROBOT_IP = f"{NET}.1", f"{NET}.2"
MASTER_PORT = 11311  # each namespace has its own ports: no clash with the host's
LCM_URL = "udpm://239.255.76.67:7667?ttl=1"
INPUT_RATE_HZ = 30.0
RATE_TOLERANCE = 0.15
TIMEOUT_S = 120


def _run(cmd: list, check: bool = True, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, check=check, timeout=60, **kw)


@pytest.fixture(scope="module")
def namespaces():
    """The two namespaces with the veth pair, loopback and a multicast route; removed afterwards."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (CAP_NET_ADMIN)")
    if shutil.which("ip") is None:
        pytest.skip("no 'ip' command (iproute2)")
    tag = uuid.uuid4().hex[:6]
    a, b = f"dmr_mocap_{tag}", f"dmr_robot_{tag}"
    va, vb = f"dmra{tag}", f"dmrb{tag}"
    r = _run(["ip", "netns", "add", a], check=False)
    if r.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {r.stderr.strip()}")
    try:
        _run(["ip", "netns", "add", b])
        _run(["ip", "link", "add", va, "type", "veth", "peer", "name", vb])
        _run(["ip", "link", "set", va, "netns", a])
        _run(["ip", "link", "set", vb, "netns", b])
        for ns, dev, ip in ((a, va, MOCAP_IP), (b, vb, ROBOT_IP)):
            ex = ["ip", "netns", "exec", ns]
            _run(ex + ["ip", "link", "set", "lo", "up"])
            _run(ex + ["ip", "addr", "add", f"{ip}/30", "dev", dev])
            _run(ex + ["ip", "link", "set", dev, "up", "multicast", "on"])
            _run(ex + ["ip", "route", "add", "224.0.0.0/4", "dev", dev])
        yield a, b
    finally:
        for ns in (a, b):
            _run(["ip", "netns", "del", ns], check=False)


def in_ns(ns: str, ip: str, command: str, **kw) -> subprocess.Popen:
    """Start ``command`` in namespace ``ns`` with the project environment, ROS_IP and ROS_MASTER_URI."""
    env = dict(os.environ, ROS_IP=ip, ROS_MASTER_URI=f"http://{ROBOT_IP}:{MASTER_PORT}", ROS_HOME=kw.pop("ros_home"))
    env.pop("ROS_HOSTNAME", None)
    script = f'source "{ROOT}/tools/env.sh" && exec {command}'
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, "bash", "-c", script],
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        **kw,
    )


def run_ns(ns: str, ip: str, command: str, timeout: float, ros_home: str) -> str:
    p = in_ns(ns, ip, command, ros_home=ros_home)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    return out


def stop(p: subprocess.Popen) -> str:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGINT)
        try:
            return p.communicate(timeout=30)[0]
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
    return p.communicate()[0]


LCM_COUNT = r"""python -c '
import select, sys, time, lcm
lc = lcm.LCM("{url}"); n = [0]
lc.subscribe("VZ4000_FRAMES", lambda c, d: n.__setitem__(0, n[0] + 1))
t0 = time.monotonic()
while time.monotonic() - t0 < {secs}:
    if select.select([lc.fileno()], [], [], 0.1)[0]: lc.handle()
print("LCM_FRAMES", n[0], {secs})
'"""


def test_stack_across_two_machines(namespaces, tmp_path):
    mocap, robot = namespaces
    home = str(tmp_path)
    procs = []
    try:
        master = in_ns(robot, ROBOT_IP, f"roscore -p {MASTER_PORT}", ros_home=home)
        procs.append(master)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            out = run_ns(robot, ROBOT_IP, "rostopic list", 20, home)
            if "/rosout" in out:
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"no master in the robot namespace: {out}")
        controller = in_ns(robot, ROBOT_IP, "roslaunch launch/icub_controller.launch backend:=mock", ros_home=home)
        procs.append(controller)
        stack = in_ns(
            mocap,
            MOCAP_IP,
            f"roslaunch launch/demo.launch robot:=false limit:=6 loop:=true lcm_url:='{LCM_URL}' signal_topics:=false",
            ros_home=home,
        )
        procs.append(stack)
        # far side: decisions, the controller's reaction, the signal rate, LCM frames over multicast
        out = run_ns(robot, ROBOT_IP, "rostopic echo -n 2 /recognizer/decision", TIMEOUT_S, home)
        assert out.count("behaviour:") == 2, out[-2000:]
        events = run_ns(robot, ROBOT_IP, "rostopic echo -n 1 /icub_controller/events", 60, home)
        assert "reaction_id:" in events, events[-2000:]
        hz = run_ns(robot, ROBOT_IP, "timeout -s INT 12 rostopic hz -w 150 /recognizer/signals", 30, home)
        rates = [float(v) for v in re.findall(r"average rate: ([0-9.]+)", hz)]
        assert rates, hz[-2000:]
        print(f"\nrobot machine: rostopic hz /recognizer/signals = {rates[-1]:.2f} Hz (input {INPUT_RATE_HZ:g} Hz)")
        assert abs(rates[-1] - INPUT_RATE_HZ) / INPUT_RATE_HZ < RATE_TOLERANCE
        lcm_out = run_ns(robot, ROBOT_IP, LCM_COUNT.format(url=LCM_URL, secs=5), 30, home)
        m = re.search(r"LCM_FRAMES (\d+) (\d+)", lcm_out)
        assert m, lcm_out[-2000:]
        frames_hz = int(m.group(1)) / int(m.group(2))
        print(f"robot machine: LCM VZ4000_FRAMES over the veth (ttl=1) = {frames_hz:.1f} frames/s")
        assert abs(frames_hz - INPUT_RATE_HZ) / INPUT_RATE_HZ < RATE_TOLERANCE
        assert stack.poll() is None and controller.poll() is None, "a launch ended early"
    finally:
        logs = [stop(p) for p in reversed(procs)]
    assert "REQUIRED process" not in "".join(logs)
