"""The YARP backend against a fake that behaves like YARP 3.12 on the wire: one connection per sender name, replies
to ``do``, ``get dons`` stuck at 0, silent faces, name-server restarts. Each test here failed on the backend that
opened its stop and command connections under one name, looked the stop port up lazily and trusted ``get dons``."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from test_robot_helpers import decision

from dmp_recognition.robot.clock import WallClock
from dmp_recognition.robot.config import build_controller, home_postures, load_config, part_specs
from dmp_recognition.robot.errors import YarpPortNotFound
from dmp_recognition.robot.model import EVENT_ABORTED, EVENT_DONE, EVENT_PREEMPTED, EVENT_STARTED
from dmp_recognition.robot.yarp_backend import normalise_robot
from dmp_recognition.robot.yarp_text import (
    NameServerClient,
    TextConnection,
    namespace_conf_name,
    read_yarp_conf,
    yarp_conf_path,
    yarp_namespace,
)
from dmp_recognition.testing.fake_yarp import FakeICub

CLIENT = "/test/client"


def _home():
    cfg = load_config()
    return home_postures(cfg, part_specs(cfg))


@pytest.fixture
def fake():
    f = FakeICub("/icubSim", home=_home())
    yield f
    f.close()


def _controller(fake, **yarp):
    cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config(**yarp)})
    return build_controller(cfg, WallClock())


def _run(ctl, seconds, until=None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        ctl.tick()
        if until is not None and until():
            return True
        time.sleep(0.005)
    return False


def _wait(cond, seconds=2.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def _connect(fake, port, name, ack=False):
    c = NameServerClient(fake.name_server.host, fake.name_server.port, name, 0.5).query(port)
    return TextConnection(c, name, 0.5, 0.5, ack=ack).open()


# ---------------------------------------------------------------- the fake tells the truth
def test_fake_closes_the_older_connection_of_the_same_sender_name(fake):
    a = _connect(fake, "/icubSim/head/rpc:i", CLIENT)
    other = _connect(fake, "/icubSim/head/rpc:i", CLIENT + "/other")
    b = _connect(fake, "/icubSim/head/rpc:i", CLIENT)
    assert b.rpc("get axes").startswith("[is] axes 6")
    assert other.rpc("get axes").startswith("[is] axes 6")  # a different name is left alone
    with pytest.raises(Exception, match="closed the connection|connection lost|is closed"):
        a.rpc("get axes")
    assert fake.head.takeovers == 1
    for c in (b, other):
        c.close()


def test_fake_answers_do_like_d_stamps_from_seq_0_and_acks_q(fake):
    s = socket.create_connection((fake.head.host, fake.head.port), 1.0)
    s.settimeout(1.0)
    f = s.makefile("rb")
    s.sendall(b"CONNACK /raw\n")
    assert f.readline().strip() == b"Welcome /raw"
    s.sendall(b"do\nget axes\n")
    reply = f.readline().decode().split()
    assert reply[:3] == ["[is]", "axes", "6"] and reply[3:5] == ["[tsta]", "0"] and reply[-1] == "[ok]"
    assert len(reply[5].replace(".", "")) >= 18  # ~20 digits of time
    assert f.readline().strip() == b"<ACK>"
    s.sendall(b"d\nset pos 2 200.0\n")  # no limits, no ramp
    assert f.readline().strip() == b"[ok]" and f.readline().strip() == b"<ACK>"
    time.sleep(0.05)  # taken at the device's next 20 ms update
    s.sendall(b"d\nget enc 2\n")
    assert f.readline().split()[2] == b"200.0"
    f.readline()
    s.sendall(b"d\nset pos 99 1.0\n")
    assert f.readline().strip() == b"[fail]"
    f.readline()
    s.sendall(b"d\nfrobnicate\n")
    assert f.readline().strip() == b"[nak]"
    f.readline()
    s.sendall(b"q\n")
    assert f.readline().strip() == b"<ACK>"
    assert f.readline() == b""  # then the socket closes
    s.close()


def test_do_replies_are_read_and_never_taken_for_the_next_answer(fake):
    c = _connect(fake, "/icubSim/head/rpc:i", CLIENT)
    c.write("get axes")  # a controlboard answers do like d
    assert _wait(lambda: len(fake.head.received) == 1)
    time.sleep(0.05)
    reply = c.rpc("get encs")  # the stale [is] axes reply is drained first
    assert reply.startswith("[is] encs (")
    assert [e.text.split()[1] for e in c.log.entries("stale")] == ["axes"]
    c.close()


# ---------------------------------------------------------------- names and the name server
def test_every_connection_has_its_own_documented_name(fake):
    ctl1 = _controller(fake, ports={"gaze": "/iKinGazeCtrl/xd:i", "blinker": "/iCubBlinker/rpc"})
    ctl2 = _controller(fake)
    try:
        n1, n2 = ctl1.backend.connection_names(), ctl2.backend.connection_names()
        names = list(n1.values()) + list(n2.values())
        assert len(set(names)) == len(names)
        pid = os.getpid()
        base = "/dmp_recognition/icub_controller"
        assert n1[("head", "stop")].startswith(f"{base}/{pid}") and n1[("head", "stop")].endswith("/head/stop")
        assert n1[("right_arm", "cmd")].endswith("/right_arm/cmd") and n1[("gaze", "cmd")].endswith("/gaze/cmd")
        ctl1.arm()
        ctl2.arm()
        ctl1.estop("a")
        ctl2.estop("b")
        assert ctl1.estop_state.delivered and ctl2.estop_state.delivered
        assert fake.head.takeovers == 0 and fake.right_arm.takeovers == 0
    finally:
        ctl1.close()
        ctl2.close()


def test_yarp3_conf_and_namespace_lookup(tmp_path, monkeypatch):
    for v in ("YARP_CONFIG_HOME", "XDG_CONFIG_HOME", "YARP_NAMESPACE", "YARP_CONF"):
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert yarp_conf_path() == tmp_path / "home/.config/yarp/yarp.conf"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    assert yarp_conf_path() == tmp_path / "xdg/yarp/yarp.conf"
    home = tmp_path / "yarphome"
    home.mkdir()
    monkeypatch.setenv("YARP_CONFIG_HOME", str(home))
    monkeypatch.setenv("YARP_CONF", str(tmp_path / "ignored"))  # a YARP 2 variable
    (home / "yarp.conf").write_text("10.0.0.1 10000 yarp\n")
    assert read_yarp_conf() == ("10.0.0.1", 10000)
    (home / "yarp_namespace.conf").write_text("/icub extra words\n")
    assert yarp_namespace() == "/icub" and namespace_conf_name("/icub") == "_icub.conf"
    (home / "_icub.conf").write_text("10.0.0.2 10001 yarp\n")
    assert read_yarp_conf() == ("10.0.0.2", 10001)
    monkeypatch.setenv("YARP_NAMESPACE", "/lab-2")
    assert yarp_conf_path() == home / "_lab_2.conf"
    assert namespace_conf_name("/root") == "yarp.conf"
    with pytest.raises(Exception, match=r"no YARP conf file .*_lab_2.conf \(namespace /lab-2\)"):
        read_yarp_conf()
    assert read_yarp_conf(namespace="/icub") == ("10.0.0.2", 10001)


def test_name_server_from_the_conf_file_and_robot_name_without_slash(fake, tmp_path, monkeypatch):
    monkeypatch.setenv("YARP_CONFIG_HOME", str(tmp_path))
    monkeypatch.setenv("YARP_NAMESPACE", "/icub")
    (tmp_path / "_icub.conf").write_text(f"{fake.name_server.host} {fake.name_server.port} yarp\n")
    assert normalise_robot("icubSim") == "/icubSim" == normalise_robot("/icubSim/")
    ctl = _controller(fake, robot="icubSim", name_server={"host": "", "port": 10000})
    try:
        ctl.arm()
        assert ctl.backend.port_names["head"] == "/icubSim/head/rpc:i"
    finally:
        ctl.close()


def test_reconnect_after_a_name_server_restart(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        fake.restart_name_server(register=False)  # registrations lost
        for b in fake.boards:
            b.drop_connections()  # and the connections are gone too
        with pytest.raises(YarpPortNotFound, match="not registered"):
            ctl.backend.ping()
        fake.register_all()  # the modules register again
        ctl.backend.ping()
        ctl.estop("after restart")
        assert ctl.estop_state.delivered
        ctl.reset()
        ctl.arm()
        assert ctl.on_decision(decision("D", "LO")).kind == EVENT_STARTED
    finally:
        ctl.close()


# ---------------------------------------------------------------- the stop path
def _stos_after(board, t0):
    return [t for t in board.stop_times if t >= t0]


def test_estop_reaches_every_part_after_a_preemption(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        assert ctl.on_decision(decision("R", "LO")).kind == EVENT_STARTED
        _run(ctl, 0.2)
        assert ctl.on_decision(decision("L", "RO", episode=2)).kind == EVENT_STARTED
        assert any(e.kind == EVENT_PREEMPTED for e in ctl.events)
        _run(ctl, 0.3)
        assert ctl.executor.busy, [e.reason for e in ctl.events if e.kind == EVENT_ABORTED]
        t0 = time.perf_counter()
        msg = ctl.estop("test")
        assert ctl.estop_state.delivered, msg
        assert _stos_after(fake.head, t0) and _stos_after(fake.right_arm, t0)
        assert fake.head.takeovers == 0 and fake.right_arm.takeovers == 0
    finally:
        ctl.close()


def test_estop_reaches_every_part_while_the_name_server_is_down(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        fake.name_server.stop()
        t0 = time.perf_counter()
        msg = ctl.estop("name server down")
        assert ctl.estop_state.delivered, msg
        assert _stos_after(fake.head, t0) and _stos_after(fake.right_arm, t0)
    finally:
        ctl.close()


def test_estop_falls_back_to_the_command_connection_when_the_stop_connection_is_gone(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        fake.name_server.stop()
        for _part, cb in ctl.backend.boards.items():
            cb.stop_port._drop()  # stop connections lost, no name server to reopen them
        t0 = time.perf_counter()
        ctl.estop("fallback")
        assert ctl.estop_state.delivered
        assert _stos_after(fake.head, t0) and _stos_after(fake.right_arm, t0)
    finally:
        ctl.close()


def test_undeliverable_estop_is_reported_as_failed(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        fake.name_server.stop()
        fake.right_arm.close()  # the arm's controlboard is gone
        msg = ctl.estop("arm gone")
        assert ctl.estop_state.active
        assert not ctl.estop_state.delivered and "right_arm" in ctl.estop_state.undelivered
        assert "head" not in ctl.estop_state.undelivered
        assert "STOP NOT DELIVERED to right_arm" in msg
        st = ctl.status()
        assert st["estop_delivered"] is False
        fails = ctl.backend.command_log.entries("fail")
        assert any("set stos NOT delivered" in e.text for e in fails)
        assert all(abs(e.wall - time.time()) < 60 for e in fails)
    finally:
        ctl.close()


CHILD = textwrap.dedent("""
    import json, sys, time
    from dmp_recognition.robot.clock import WallClock
    from dmp_recognition.robot.config import build_controller, load_config
    cfg = load_config(overrides=json.loads(sys.argv[1]))
    ctl = build_controller(cfg, WallClock())
    ctl.arm()
    ctl.disarm("child")           # sends set stos on its own stop connections
    print("ready", flush=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 20 and sys.stdin.readline().strip() != "quit":
        pass
    ctl.close()
""")


def test_estop_reaches_every_part_with_two_controller_processes(fake):
    ov = {"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config()}
    ctl = build_controller(load_config(overrides=ov), WallClock())
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1] / "src"), env.get("PYTHONPATH", "")])
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, json.dumps(ov)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        ctl.arm()
        ctl.disarm("parent")  # our stop connections are open and used once
        line = child.stdout.readline()
        assert line.strip() == "ready", line
        ctl.arm()
        t0 = time.perf_counter()
        msg = ctl.estop("two processes")
        assert ctl.estop_state.delivered, msg
        assert _stos_after(fake.head, t0) and _stos_after(fake.right_arm, t0)
        assert len(set(fake.head.clients)) >= 4  # two processes, two connections each on the head
        assert fake.head.takeovers == 0 and fake.right_arm.takeovers == 0
        ctl.reset()
        ctl.arm()
        ctl.backend.ping()  # our command connections survived the other process too
    finally:
        child.communicate("quit\n", timeout=30)
        ctl.close()


def test_close_sends_no_stop_when_never_armed(fake):
    ctl = _controller(fake)
    ctl.close()
    assert "set stos" not in fake.head.texts() and "set stos" not in fake.right_arm.texts()


# ---------------------------------------------------------------- reactions on a robot that behaves like YARP
def test_full_reaction_completes_when_dons_stays_zero():
    with FakeICub("/icubSim", home=_home(), ramp=True, dons_always_zero=True) as f:
        ctl = _controller(f)
        try:
            ctl.arm()
            assert ctl.on_decision(decision("L", "RO")).kind == EVENT_STARTED
            assert _run(ctl, 15.0, until=lambda: not ctl.executor.busy)
            assert ctl.events[-1].kind == EVENT_DONE, [e.reason for e in ctl.events]
            assert f.emotions.texts()[-2:] == ["set leb neu", "set reb neu"]  # through the neutral step
            np.testing.assert_allclose(f.right_arm.positions()[:4], [-30.0, 30.0, 0.0, 45.0], atol=0.5)
            assert all(
                "dons 0" in e.text for e in ctl.backend.command_log.entries("recv") if e.text.startswith("[is] dons")
            )
        finally:
            ctl.close()


def test_silent_face_does_not_abort_a_reaction():
    with FakeICub("/icubSim", home=_home(), face_replies=False) as f:
        ctl = _controller(f)
        try:
            ctl.arm()
            ev = ctl.on_decision(decision("D", "LO"))
            assert ev.kind == EVENT_STARTED, ev.reason
            assert _run(ctl, 15.0, until=lambda: not ctl.executor.busy)
            assert ctl.events[-1].kind == EVENT_DONE, [e.reason for e in ctl.events]
            assert ctl.backend.face_replies is False
            assert _wait(lambda: f.emotions.state["leb"] == "neu" and "S48" in f.emotions.raw)
            assert f.emotions.texts()[:2] == ["set leb sur", "set reb sur"]
        finally:
            ctl.close()


def test_eyelids_are_reopened_after_a_backend_error(fake):
    ctl = _controller(fake)
    try:
        ctl.arm()
        ctl.tick()  # a fresh state sample: the plan check reads no encoder
        fake.right_arm.fail_next = 1  # the counter action's first command fails after the blink closed the eyes
        ev = ctl.on_decision(decision("R", "LO"))
        assert ev.kind != EVENT_STARTED and "backend error" in ev.reason
        assert _wait(lambda: fake.emotions.raw[-1:] == ["S48"]), fake.emotions.raw
        assert fake.emotions.raw == ["S24", "S48"]
    finally:
        ctl.close()


def test_arming_warns_about_a_joint_resting_outside_its_limits():
    home = _home()
    home["right_arm"][7] = 75.0  # r_hand_finger beyond its 60 deg limit (no reaction moves it)
    with FakeICub("/icubSim", home=home) as f:
        ctl = _controller(f)
        try:
            msg = ctl.arm()
            assert ctl.armed and "WARNING" in msg and "r_hand_finger rests at 75.00 deg" in msg
            assert "every reaction moving right_arm will be refused" in msg
            assert ctl.status()["arm_warnings"]
            ev = ctl.on_decision(decision("R", "LO"))
            assert ev.kind != EVENT_STARTED and "r_hand_finger" in ev.reason
        finally:
            ctl.close()


def test_command_log_records_timeouts_with_wall_clock_time(fake):
    ctl = _controller(fake, timeout=0.2)
    try:
        fake.head.silent = True
        with pytest.raises(Exception, match="no reply within"):
            ctl.backend.positions("head")
        fails = ctl.backend.command_log.entries("fail", "/icubSim/head/rpc:i")
        assert fails and "no reply within 0.2 s" in fails[-1].text
        assert abs(fails[-1].wall - time.time()) < 30 and fails[-1].iso.startswith(time.strftime("%Y-", time.gmtime()))
    finally:
        fake.head.silent = False
        ctl.close()


def test_a_silent_part_does_not_delay_the_stop_of_the_others(fake):
    ctl = _controller(fake, timeout=1.0)
    try:
        ctl.arm()
        fake.head.silent = True
        t0 = time.perf_counter()
        msg = ctl.estop("head silent")
        assert _stos_after(fake.right_arm, t0)
        assert fake.right_arm.stop_times[-2] - t0 < 0.8  # not behind the head's 1 s timeouts
        assert not ctl.estop_state.delivered and set(ctl.estop_state.undelivered) == {"head"}, msg
    finally:
        fake.head.silent = False
        ctl.close()
