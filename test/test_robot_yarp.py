"""YARP text-protocol client and backend against the in-test fake name server and ports (127.0.0.1, port 0)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_robot_helpers import decision

from dmp_recognition.local_ports import free_port
from dmp_recognition.robot.backend import CommandLog
from dmp_recognition.robot.bottle import Vocab, format_bottle, format_float, parse_bottle, parse_reply
from dmp_recognition.robot.clock import WallClock
from dmp_recognition.robot.config import build_controller, home_postures, load_config, part_specs
from dmp_recognition.robot.errors import (
    YarpCommandFailed,
    YarpConnectionClosed,
    YarpError,
    YarpNak,
    YarpPortNotFound,
    YarpTimeout,
)
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, EVENT_DONE, EVENT_STARTED
from dmp_recognition.robot.yarp_backend import ControlBoardClient, YarpBackend
from dmp_recognition.robot.yarp_text import NameServerClient, TextConnection, YarpPort, read_yarp_conf
from dmp_recognition.testing.fake_yarp import FakeControlBoard, FakeICub

CLIENT = "/test/client"


@pytest.fixture
def fake():
    cfg = load_config()
    f = FakeICub("/icubSim", home=home_postures(cfg, part_specs(cfg)))
    yield f
    f.close()


def _port(f, name, timeout=0.3, log=None):
    ns = NameServerClient(f.name_server.host, f.name_server.port, CLIENT, timeout, log=log)
    return YarpPort(name, ns, CLIENT, timeout, timeout, attempts=1, backoff=0.01, log=log)


def _board(f, part="head", timeout=0.3, log=None):
    return ControlBoardClient(_port(f, f"/icubSim/{part}/rpc:i", timeout, log))


# ---------------------------------------------------------------- bottle text
def test_bottle_encoding_follows_the_text_rules():
    assert format_bottle([Vocab("set"), Vocab("poss"), [1.0, -2.5, 10.0, 1e-5]]) == "set poss (1.0 -2.5 10.0 1.0e-05)"
    assert format_bottle([Vocab("set"), Vocab("pos"), 3, 10.0], "brackets") == "[set] [pos] 3 10.0"
    assert format_bottle(["S24", "two words", 'q"uote']) == 'S24 "two words" "q\\"uote"'
    assert format_float(10) == "10.0"
    with pytest.raises(ValueError, match="non-finite"):
        format_float(float("nan"))
    assert parse_bottle('[is] encs (1.0 -2 "a b") x') == ["is", "encs", [1.0, -2, "a b"], "x"]


@pytest.mark.parametrize(
    "line,echo,status,values",
    [
        ("[is] enc 10.0 [tsta] 1 1797285213.24 [ok]", ("enc",), "ok", [10.0]),
        ("[is] enc 10.0 [ok]", ("enc",), "ok", [10.0]),  # older YARP: no stamp
        ("[is] encs (1.0 2.5) [tsta] 7 12.5 [ok]", ("encs",), "ok", [[1.0, 2.5]]),
        ("[is] 3 [pos] [tsta] 2 1.0 [ok]", ("icmd", "cmod"), "ok", [3, "pos"]),
        ("[fail]", (), "fail", []),
        ("[nak]", (), "nak", []),
        ("[ack]", (), "ack", []),
    ],
)
def test_reply_parser_accepts_stamped_unstamped_and_status_forms(line, echo, status, values):
    r = parse_reply(line, echo)
    assert r.status == status and r.values == values


# ---------------------------------------------------------------- name server
@pytest.mark.parametrize("protocol", ["connect", "legacy"])
def test_name_server_query_sends_the_documented_lines(fake, protocol):
    ns = NameServerClient(fake.name_server.host, fake.name_server.port, CLIENT, 0.5, protocol)
    c = ns.query("/icubSim/head/rpc:i")
    assert (c.host, c.port, c.carrier) == (fake.head.host, fake.head.port, "tcp")
    lines = list(fake.name_server.lines)
    if lines and lines[-1] == "q":  # the closing "q" may or may not have been read by the fake yet
        lines = lines[:-1]
    if protocol == "connect":
        assert lines[-3:] == [f"CONNECT {CLIENT}", "d", "query /icubSim/head/rpc:i"]
    else:
        assert fake.name_server.lines[-1] == "NAME_SERVER query /icubSim/head/rpc:i"
    with pytest.raises(YarpPortNotFound, match="/icubSim/torso/rpc:i is not registered"):
        ns.query("/icubSim/torso/rpc:i")


def test_name_server_down_and_registered_but_dead_port_give_clear_errors(fake):
    dead = free_port()  # nothing listens there
    with pytest.raises(YarpConnectionClosed, match="name server"):
        NameServerClient("127.0.0.1", dead, CLIENT, 0.3).query("/x")
    fake.name_server.register("/ghost/rpc:i", "127.0.0.1", dead)
    with pytest.raises(YarpConnectionClosed, match="cannot connect to /ghost/rpc:i"):
        _port(fake, "/ghost/rpc:i").rpc("get axes")


def test_yarp_conf_file(tmp_path):
    p = tmp_path / "yarp.conf"
    p.write_text("192.168.0.3 10000 yarp\n")
    assert read_yarp_conf(p) == ("192.168.0.3", 10000)
    p.write_text("garbage")
    with pytest.raises(YarpError, match=r"expected '<ip> <port> \[yarp\]'"):
        read_yarp_conf(p)
    with pytest.raises(YarpError, match="no YARP conf file"):
        read_yarp_conf(tmp_path / "missing.conf")


# ---------------------------------------------------------------- controlboard client
def test_controlboard_client_sends_exactly_the_expected_lines(fake):
    fake.head.ramp = True  # a physical robot moves at the reference speed (fakeMotionControl jumps)
    log = CommandLog()
    cb = _board(fake, log=log)
    assert cb.axes() == 6
    assert cb.limits(2) == (-55.0, 55.0)
    assert cb.control_mode(0) == "pos"
    enc = cb.encoders()
    np.testing.assert_allclose(enc, [0, 0, 0, 0, 0, 10.0])
    cb.set_ref_speeds([10.0, 10.0, 20.0, 10.0, 10.0, 10.0])
    cb.position_move([0.0, 0.0, 2.0, 0.0, 0.0, 10.0])
    time.sleep(0.04)  # the device takes the command at its next 20 ms update
    assert cb.motion_done() is False
    time.sleep(0.15)
    assert cb.motion_done() is True
    cb.stop()
    assert fake.head.received == [
        ("d", "get axes"),
        ("d", "get llim 2"),
        ("d", "get icmd cmod 0"),
        ("d", "get encs"),
        ("d", "set vels (10.0 10.0 20.0 10.0 10.0 10.0)"),
        ("d", "set poss (0.0 0.0 2.0 0.0 0.0 10.0)"),
        ("d", "get dons"),
        ("d", "get dons"),
        ("d", "set stos"),
    ]
    assert fake.head.lines[0] == f"CONNECT {CLIENT}"
    sent = [e.text for e in log.entries("sent", "/icubSim/head/rpc:i")]
    recv = [e.text for e in log.entries("recv", "/icubSim/head/rpc:i")]
    assert sent[0] == f"CONNECT {CLIENT}" and sent[1] == "d get axes" and len(recv) == len(sent)
    assert recv[0] == f"Welcome {CLIENT}" and recv[1].startswith("[is] axes 6 [tsta]")


def test_fail_and_nak_replies_raise_clear_errors(fake):
    cb = _board(fake)
    fake.head.fail_next = 1
    with pytest.raises(YarpCommandFailed, match=r"'set poss \(.*\)' answered '\[fail\]'"):
        cb.position_move([0.0] * 6)
    n = len(fake.head.received)
    with pytest.raises(YarpCommandFailed, match="joint 9 out of range"):
        cb.limits(9)  # YARP answers [ok] with another joint's limits: the client checks the index itself
    assert all(t != "get llim 9" for _, t in fake.head.received[n:])
    with pytest.raises(YarpCommandFailed):
        cb.position_move([0.0] * 5)  # wrong list size -> [fail]
    fake.head.classic = False
    with pytest.raises(YarpNak, match="does not understand the classic controlboard text vocabulary"):
        cb.axes()


def test_timeout_on_a_silent_port_then_recovery(fake):
    cb = _board(fake, timeout=0.2)
    assert cb.axes() == 6
    fake.head.silent = True
    t0 = time.monotonic()
    with pytest.raises(YarpTimeout, match=r"/icubSim/head/rpc:i at 127.0.0.1:\d+: no reply within 0.2 s"):
        cb.position_move([0.0] * 6)
    assert 0.15 < time.monotonic() - t0 < 3.0  # the reply timeout, not a hang
    fake.head.silent = False
    assert cb.axes() == 6  # dropped connection re-established through the name server
    assert fake.head.connections == 2


def test_closed_socket_is_reported_and_reads_reconnect(fake):
    cb = _board(fake)
    assert cb.axes() == 6
    fake.head.close_next = True
    with pytest.raises(YarpConnectionClosed, match="closed the connection"):
        cb.position_move([0.0] * 6)  # motion commands are never resent
    fake.head.close_next = True
    assert cb.encoders().shape == (6,)  # reads reconnect once and retry
    assert fake.head.connections == 3


def test_plain_data_port_without_reply_times_out_and_connack_is_supported(fake):
    port = _port(fake, "/icubSim/face/raw/in", timeout=0.2)
    port.write("S24")
    with pytest.raises(YarpTimeout):
        port.rpc("S24")
    c = TextConnection(
        NameServerClient(fake.name_server.host, fake.name_server.port, CLIENT, 0.5).query("/icubSim/head/rpc:i"),
        CLIENT,
        0.5,
        0.5,
        ack=True,
    ).open()
    assert parse_reply(c.rpc("get axes"), ("axes",)).values == [6]
    c.write("get axes")
    c.close()
    t0 = time.monotonic()
    while fake.head.lines[-1:] != ["q"] and time.monotonic() - t0 < 1.0:
        time.sleep(0.01)
    assert fake.head.lines[-6:] == [f"CONNACK {CLIENT}", "d", "get axes", "do", "get axes", "q"]


def test_unstamped_controlboard_replies(fake):
    board = FakeControlBoard("/old/head/rpc:i", DEFAULT_LIMITS_DEG["head"], stamp=False)
    fake.name_server.register(board.name, board.host, board.port)
    try:
        cb = ControlBoardClient(_port(fake, board.name))
        assert cb.axes() == 6 and cb.limits(0) == (-40.0, 30.0) and cb.encoders().shape == (6,)
    finally:
        board.close()


# ---------------------------------------------------------------- backend + controller
def _yarp_controller(fake, **yarp):
    cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": fake.yarp_config(**yarp)})
    return build_controller(cfg, WallClock())


def _run_wall(ctl, seconds, until=None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        ctl.tick()
        if until is not None and until():
            return
        time.sleep(0.005)


def test_yarp_backend_starts_disarmed_reads_limits_and_reacts(fake):
    ctl = _yarp_controller(fake, ports={"gaze": "/iKinGazeCtrl/xd:i", "blinker": "/iCubBlinker/rpc"})
    try:
        assert not ctl.armed and ctl.limits.source == {"head": "robot", "right_arm": "robot"}
        assert ctl.on_decision(decision("R", "RO")).kind != EVENT_STARTED  # disarmed: nothing sent
        assert fake.emotions.received == [] and fake.right_arm.texts()[-1].startswith("get llim")
        fake.head.modes[4] = "idl"
        ctl.arm()  # sets joint 4 back to position mode
        assert fake.head.modes[4] == "pos" and "set icmd cmod 4 pos" in fake.head.texts()
        n_arm = len(fake.right_arm.received)
        ev = ctl.on_decision(decision("R", "RO"))
        assert ev.kind == EVENT_STARTED, ev.reason
        assert fake.emotions.texts()[:3] == ["set leb sur", "set reb sur", "set raw S24"]
        assert fake.blinker.texts() == ["stop"]  # external blinker paused around the scripted blink
        # the gaze target goes out on a streaming port (no reply to wait for): give the fake's reader a moment
        deadline = time.monotonic() + 2.0
        while not fake.gaze_stream.points and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(fake.gaze_stream.points) == 1 and fake.gaze_stream.texts("do")
        x, y, z = fake.gaze_stream.points[0]
        assert (x, y, z) == pytest.approx((-0.50, -0.17, 0.30))
        arm_cmds = [t for t in fake.right_arm.texts()[n_arm:] if t != "get encs"]
        assert arm_cmds[0].startswith("set vels (") and arm_cmds[1].startswith(
            "set poss (-55.0 20.0 50.0 55.0 0.0 -10.0 10.0"
        )
        _run_wall(ctl, 10.0, until=lambda: not ctl.executor.busy)
        assert ctl.events[-1].kind == EVENT_DONE, [e.reason for e in ctl.events]
        assert fake.blinker.texts() == ["stop", "start"]
        assert fake.emotions.texts()[-2:] == ["set leb neu", "set reb neu"] and "set raw S48" in fake.emotions.texts()
        np.testing.assert_allclose(fake.right_arm.positions()[:4], [-30.0, 30.0, 0.0, 45.0], atol=0.5)
        entries = ctl.backend.command_log.entries()
        assert any(e.direction == "recv" and e.text == "[ok]" for e in entries)
    finally:
        ctl.close()


def test_yarp_estop_sends_stos_on_every_part_and_watchdog_trips_on_silence(fake):
    ctl = _yarp_controller(fake)
    try:
        ctl.arm()
        ctl.on_decision(decision("L", "LO"))
        _run_wall(ctl, 0.2)
        ctl.estop("test")
        assert "set stos" in fake.head.texts() and "set stos" in fake.right_arm.texts()
        time.sleep(0.05)
        p1 = fake.right_arm.positions()
        time.sleep(0.2)
        np.testing.assert_allclose(fake.right_arm.positions(), p1)
        ctl.reset()
        ctl.arm()
        fake.head.silent = True
        fake.right_arm.silent = True
        _run_wall(ctl, 5.0, until=lambda: ctl.estop_state.active)
        assert ctl.estop_state.active and "watchdog" in ctl.estop_state.reason
        assert "no reply" in ctl.estop_state.reason
    finally:
        fake.head.silent = fake.right_arm.silent = False
        ctl.close()


def test_missing_ports_give_clear_errors(fake):
    with pytest.raises(YarpPortNotFound, match="/icub/head/rpc:i is not registered"):
        _yarp_controller(fake, robot="/icub")  # wrong prefix: the fake is /icubSim
    ctl = _yarp_controller(fake, ports={"emotions": "/nobody/emotions/in"})
    try:
        ctl.arm()
        ev = ctl.on_decision(decision("D", "LO"))
        assert "/nobody/emotions/in is not registered" in ev.reason
    finally:
        ctl.close()


def test_gaze_rpc_look_3d_expects_ack(fake):
    specs = part_specs(load_config())
    ns = NameServerClient(fake.name_server.host, fake.name_server.port, CLIENT, 0.5)
    b = YarpBackend(
        specs,
        ns,
        {"head": "{robot}/head/rpc:i", "right_arm": "{robot}/right_arm/rpc:i", "gaze": "/iKinGazeCtrl/rpc"},
        "/icubSim",
        CLIENT,
    )
    try:
        b.look_at((-0.4, 0.1, 0.2))
        assert fake.gaze_rpc.texts() == ["look 3D (-0.4 0.1 0.2)"]
        assert fake.gaze_rpc.points == [(-0.4, 0.1, 0.2)]
    finally:
        b.close()
