"""The fake YARP robot and real YARP programs answer the same wire exchanges the same way, and the controller runs on
both. Each test runs against the fake (always) and against a local robot of real YARP programs
(:mod:`dmp_recognition.testing.real_yarp`: yarpserver, yarpdev with fakeMotionControl, ``yarp read`` as the face)
where YARP is installed; ``make test-real-yarp`` runs the real side and fails when YARP is missing. The expected
replies were read off YARP 3.12.3: a test that passes on the fake and fails on real YARP is a fake that lies."""

from __future__ import annotations

import os
import re
import socket
import time

import numpy as np
import pytest
from test_robot_helpers import decision

from dmp_recognition.robot.clock import WallClock
from dmp_recognition.robot.config import build_controller, home_postures, load_config, part_specs
from dmp_recognition.robot.errors import YarpPortNotFound
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, EVENT_DONE, EVENT_STARTED
from dmp_recognition.robot.yarp_text import NameServerClient, TextConnection
from dmp_recognition.testing.fake_yarp import FakeICub
from dmp_recognition.testing.real_yarp import LocalYarpRobot, find_yarp

ROBOT = "/icubSim"
HEAD, ARM, FACE = f"{ROBOT}/head/rpc:i", f"{ROBOT}/right_arm/rpc:i", f"{ROBOT}/face/emotions/in"
STAMP = re.compile(r"\[tsta\] \d+ \d+\.\d+")
REQUIRE_REAL = os.environ.get("DMP_REQUIRE_REAL_YARP", "") == "1"


def _home():
    cfg = load_config()
    return home_postures(cfg, part_specs(cfg))


class FakePeer:
    """The fake configured like the real set-up: fakeMotionControl's ``get dons`` (always 0), a silent face."""

    kind = "fake"

    def __init__(self):
        self.robot = FakeICub(ROBOT, gaze=False, blinker=False, home=_home(), dons_always_zero=True, face_replies=False)
        self.address = (self.robot.name_server.host, self.robot.name_server.port)

    def restart_name_server(self):
        self.robot.restart_name_server(register=False)

    def yarp_config(self):
        return self.robot.yarp_config()

    def close(self):
        self.robot.close()


class RealPeer:
    kind = "real"

    def __init__(self):
        self.robot = LocalYarpRobot(ROBOT, home=_home())
        self.address = self.robot.address

    def restart_name_server(self):
        self.robot.stop_name_server()
        self.robot.start_name_server()

    def yarp_config(self):
        return self.robot.yarp_config()

    def close(self):
        self.robot.close()


@pytest.fixture(params=["fake", "real"])
def peer(request):
    if request.param == "real" and find_yarp() is None:
        if REQUIRE_REAL:
            pytest.fail("DMP_REQUIRE_REAL_YARP=1 but yarpserver/yarpdev/yarp are not found (set YARP_BIN)")
        pytest.skip("YARP not installed (yarpserver, yarpdev, yarp); make test-real-yarp runs this side")
    p = FakePeer() if request.param == "fake" else RealPeer()
    yield p
    p.close()


class Raw:
    """A bare text-carrier socket: exactly the lines the peer sends, ``<ACK>`` and end of stream included."""

    def __init__(self, peer, port: str, name: str, connack: bool = False):
        c = NameServerClient(*peer.address, name, 2.0).query(port)
        self.s = socket.create_connection((c.host, c.port), 2.0)
        self.buf = b""
        self.s.sendall(f"{'CONNACK' if connack else 'CONNECT'} {name}\n".encode())
        assert self.lines(1) == [f"Welcome {name}"]

    def send(self, kind: str, text: str = "") -> None:
        self.s.sendall(f"{kind}\n{text}\n".encode() if text else f"{kind}\n".encode())

    def lines(self, n: int, timeout: float = 2.0) -> list:
        """The next ``n`` lines (fewer if the stream ends; "<EOF>" marks the end), stamps normalised."""
        out: list = []
        deadline = time.monotonic() + timeout
        while len(out) < n:
            while b"\n" in self.buf and len(out) < n:
                line, self.buf = self.buf.split(b"\n", 1)
                out.append(STAMP.sub("[tsta] SEQ TIME", line.decode().rstrip("\r")))
            if len(out) >= n:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self.s.settimeout(left)
            try:
                chunk = self.s.recv(4096)
            except TimeoutError:
                break
            except OSError:
                chunk = b""
            if not chunk:
                out.append("<EOF>")
                break
            self.buf += chunk
        return out

    def rpc(self, text: str, kind: str = "d") -> str:
        self.send(kind, text)
        got = self.lines(1)
        assert got, f"no reply to {kind} {text!r}"
        return got[0]

    def close(self):
        self.s.close()


def _until(cond, seconds: float) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def _stamped(body: str) -> str:
    return f"[is] {body} [tsta] SEQ TIME [ok]"


def test_name_server_registrations_and_unknown_ports(peer):
    r = Raw(peer, "/root", "/likeness/ns")
    r.send("d", f"query {HEAD}")
    reg, end = r.lines(2)
    assert re.fullmatch(rf"registration name {HEAD} ip \S+ port \d+ type tcp", reg) and end == "*** end of message"
    r.send("d", "query /nobody/here")
    assert r.lines(1) == ["*** end of message"]
    r.close()


def test_controlboard_replies(peer):
    r = Raw(peer, HEAD, "/likeness/board")
    n = len(DEFAULT_LIMITS_DEG["head"])
    assert r.rpc("get axes") == _stamped(f"axes {n}")
    lo, hi = DEFAULT_LIMITS_DEG["head"][0]
    assert r.rpc("get llim 0") == _stamped(f"llim {lo:.1f} {hi:.1f}")
    assert re.fullmatch(r"\[is\] llim \S+ \S+ \[tsta\] SEQ TIME \[ok\]", r.rpc("get llim 99"))  # no index check
    assert re.fullmatch(r"\[is\] encs \((\S+ ){5}\S+\) \[tsta\] SEQ TIME \[ok\]", r.rpc("get encs"))
    assert r.rpc("set vels (" + " ".join(["10.0"] * n) + ")") == "[ok]"
    stale = 0  # the device applies a command at its next 20 ms update: a read right after it can be old
    for value in (10.0, 12.0, 10.0, 12.0, 10.0):
        assert r.rpc(f"set pos 0 {value}") == "[ok]"
        stale += r.rpc("get enc 0") != _stamped(f"enc {value}")
    assert stale >= 1
    assert _until(lambda: r.rpc("get enc 0") == _stamped("enc 10.0"), 0.5)  # then it is there (no ramp)
    assert r.rpc("get dons") == _stamped("dons 0")  # fakeMotionControl never reports done
    assert r.rpc("get don 0") == _stamped("don 0")
    assert r.rpc("get icmd cmod 0") == _stamped("0 [pos]")
    assert r.rpc("get icmd cmds") == _stamped("[cmds] (" + " ".join(["[pos]"] * n) + ")")
    for bad, reply in (
        ("set pos 99 10.0", "[fail]"),
        ("get enc 99", "[fail]"),
        ("set poss (1.0 2.0)", "[fail]"),
        ("get foo", "[fail]"),
        ("bogus", "[nak]"),
    ):
        assert r.rpc(bad) == reply, bad
    assert r.rpc("set sto 0") == "[ok]" and r.rpc("set stos") == "[ok]"
    r.close()


def test_control_modes_gate_motion_and_any_vocab_is_stored(peer):
    r = Raw(peer, HEAD, "/likeness/modes")
    before = r.rpc("get encs")
    assert r.rpc("set icmd cmod 0 idl") == "[ok]"
    assert r.rpc("get icmd cmod 0") == _stamped("0 [idl]")
    assert r.rpc("set poss (5.0 5.0 5.0 5.0 5.0 5.0)") == "[ok]"  # [ok], but the idle joint does not move
    assert _until(lambda: " 5.0 5.0 5.0 5.0 5.0)" in r.rpc("get encs"), 0.5)
    assert r.rpc("get encs").split("(")[1].split()[0] == before.split("(")[1].split()[0]
    assert r.rpc("set icmd cmod 0 bogus") == "[ok]"  # any vocab is taken, as 4 characters
    assert r.rpc("get icmd cmod 0") == _stamped("0 [bogu]")
    assert r.rpc("set icmd cmod 9 pos") == "[fail]"
    assert r.rpc("set icmd cmod 0 pos") == "[ok]"
    r.close()


def test_do_is_answered_like_d_and_connack_acknowledges(peer):
    r = Raw(peer, HEAD, "/likeness/do")
    assert r.rpc("get axes", kind="do") == _stamped("axes 6")
    r.send("q")
    assert r.lines(1) == ["<EOF>"]  # CONNECT: q closes without a word
    a = Raw(peer, HEAD, "/likeness/ack", connack=True)
    a.send("d", "get axes")
    assert a.lines(2) == [_stamped("axes 6"), "<ACK>"]
    a.send("do", "get axes")
    assert a.lines(2) == [_stamped("axes 6"), "<ACK>"]
    a.send("q")
    assert a.lines(2) == ["<ACK>", "<EOF>"]


def test_same_sender_name_takes_over(peer):
    first = Raw(peer, HEAD, "/likeness/same")
    second = Raw(peer, HEAD, "/likeness/same")
    assert first.lines(1) == ["<EOF>"]  # the older connection is closed at once
    assert second.rpc("get axes") == _stamped("axes 6")
    other = Raw(peer, HEAD, "/likeness/other")  # another name does not disturb it
    assert other.rpc("get axes") == _stamped("axes 6") and second.rpc("get axes") == _stamped("axes 6")
    for c in (second, other):
        c.close()


def test_plain_reader_never_replies_but_acknowledges_under_connack(peer):
    r = Raw(peer, FACE, "/likeness/face")
    r.send("d", "set leb sur")
    r.send("do", "set reb sur")
    assert r.lines(1, timeout=0.5) == []
    a = Raw(peer, FACE, "/likeness/face_ack", connack=True)
    a.send("d", "set leb sur")
    assert a.lines(1) == ["<ACK>"]
    a.send("do", "set reb sur")
    assert a.lines(1) == ["<ACK>"] and a.lines(1, timeout=0.3) == []
    for c in (r, a):
        c.close()


def _controller(peer):
    cfg = load_config(overrides={"backend": "yarp", "blinker": {"enabled": False}, "yarp": peer.yarp_config()})
    return build_controller(cfg, WallClock())


def _run(ctl, seconds, until):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        ctl.tick()
        if until():
            return True
        time.sleep(0.005)
    return False


def _encoders(peer, port):
    c = TextConnection(NameServerClient(*peer.address, "/likeness/read", 2.0).query(port), "/likeness/read", 2.0, 2.0)
    try:
        line = c.open().rpc("get encs")
    finally:
        c.close()
    return np.array([float(v) for v in line.split("(")[1].split(")")[0].split()])


def test_controller_reacts_and_stops(peer):
    ctl = _controller(peer)
    try:
        assert not ctl.armed and ctl.limits.source == {"head": "robot", "right_arm": "robot"}
        warnings = ctl.arm()
        assert ctl.armed, warnings
        ev = ctl.on_decision(decision("R", "RO"))
        assert ev.kind == EVENT_STARTED, ev.reason
        assert _run(ctl, 20.0, until=lambda: not ctl.executor.busy), "reaction did not finish"
        assert ctl.events[-1].kind == EVENT_DONE, [e.reason for e in ctl.events]
        assert ctl.backend.face_replies is False  # the face is a plain reader: detected, not waited for
        np.testing.assert_allclose(_encoders(peer, ARM)[:4], [-30.0, 30.0, 0.0, 45.0], atol=0.5)
        msg = ctl.estop("likeness")
        assert ctl.estop_state.delivered, msg
        sent = [e.text for e in ctl.backend.command_log.entries("sent")]
        assert sum("set stos" in t for t in sent) >= 2
    finally:
        ctl.close()


def test_open_connections_survive_a_name_server_restart_and_lookups_fail_clearly(peer):
    ctl = _controller(peer)
    try:
        ctl.arm()
        peer.restart_name_server()  # yarpserver restarted: every registration is lost
        ctl.backend.ping()  # the open connections do not need the name server
        with pytest.raises(YarpPortNotFound, match="not registered"):
            NameServerClient(*peer.address, "/likeness/late", 2.0).query(HEAD)
        msg = ctl.estop("after restart")
        assert ctl.estop_state.delivered, msg
    finally:
        ctl.close()
