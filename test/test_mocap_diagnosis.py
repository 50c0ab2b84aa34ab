"""Driver diagnostics name the likely cause: wrong framing, markers never seen (with their ids), no frames, not
connected, rate mismatch; OK only while frames are published."""

import socket
import time

import numpy as np
import pytest

from dmp_recognition.mocap import diagnosis as dg
from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.driver import Vz4000Driver
from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming
from dmp_recognition.mocap.lcm_io import LcmCollector, lcm_publish_error
from dmp_recognition.testing.mocap import free_udp_port, unique_lcm_url
from dmp_recognition_lcm import driver_status_t

STATUS = "VZ4000_STATUS"
MM = np.array([[250.0, -350.0, 1500.0], [-170.0, -150.0, 1150.0], [170.0, -150.0, 1150.0]])


def udp_config(url, framing="astrobee"):
    return load_config(
        overrides={
            "lcm": {"url": url, "status_rate_hz": 10.0},
            "status": {"stdout_interval_s": 0},
            "transport": {"kind": "udp", "udp": {"host": "127.0.0.1", "port": free_udp_port()}},
            "framing": {"kind": framing},
        }
    )


def wait_status(col, pred, timeout_s=8.0):
    assert col.wait_for(STATUS, 1, timeout_s=timeout_s, predicate=pred), [
        (m.level, m.diagnosis) for m in col.get(STATUS)[-3:]
    ]
    return [m for m in col.get(STATUS) if pred(m)][-1]


@pytest.mark.parametrize(
    "framing, payload, advice",
    [
        ("astrobee", lambda k: AsciiLineFraming().encode(k / 30, [1, 1, 1], [1, 2, 3], MM), "framing.kind: ascii"),
        ("ascii", lambda k: AstrobeeFraming().encode(k / 30, [1, 1, 1], [1, 2, 3], MM), "framing.kind: astrobee"),
    ],
)
def test_wrong_framing_is_an_error_that_names_the_right_one(framing, payload, advice):
    url = unique_lcm_url()
    cfg = udp_config(url, framing)
    col = LcmCollector(url, {STATUS: driver_status_t.decode}).start()
    with Vz4000Driver(cfg, print_fn=None) as drv, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        end = time.monotonic() + 5
        while drv.state != driver_status_t.STATE_CONNECTED and time.monotonic() < end:
            time.sleep(0.01)
        for k in range(20):
            s.sendto(payload(k), ("127.0.0.1", cfg.transport.udp_port))
        st = wait_status(col, lambda m: m.parse_errors >= 20)
        line = drv.status_line()
    col.stop()
    assert st.level == driver_status_t.LEVEL_ERROR and st.frames_published == 0
    assert "check framing (astrobee/ascii)" in st.diagnosis and advice in st.diagnosis, st.diagnosis
    assert "ERROR: no valid frame" in line


def snap(**kw):
    base = dict(
        time_s=100.0,
        connected=True,
        source="udp://0.0.0.0:9090 astrobee",
        transport_kind="udp",
        framing="astrobee",
        counters={
            k: 0
            for k in (
                "frames_parsed",
                "frames_published",
                "frames_repeated",
                "frames_half_updated",
                "frames_dropped",
                "parse_errors",
                "bytes_discarded",
                "jump_rejections",
                "time_wraps",
                "reconnects",
                "time_rejections",
                "time_resets",
                "internal_errors",
                "bytes_overflowed",
            )
        },
        seconds_since_last_frame=0.01,
        expected_rate_hz=30.0,
        markers=[("wrist", 1, 1, 100, 100), ("LO", 1, 2, 100, 100), ("RO", 1, 3, 100, 100)],
    )
    counters = kw.pop("counters", {})
    s = dg.Snapshot(**{**base, **kw})
    s.counters.update(counters)
    return s


def test_healthy_driver_is_ok():
    c = {"frames_parsed": 100, "frames_published": 100}
    assert dg.diagnose(snap(counters=c), snap(time_s=99.0), 0.0) == (dg.LEVEL_OK, "")


def test_configured_markers_never_seen_are_named_with_their_ids_and_what_the_device_sends():
    s = snap(
        counters={"frames_parsed": 100, "frames_published": 100},
        markers=[("wrist", 1, 1, 100, 100), ("LO", 1, 2, 0, 0), ("RO", 1, 3, 0, 0)],
        unconfigured_ids=[(1, 5), (1, 6)],
    )
    level, text = dg.diagnose(s, None, 0.0)
    assert level == dg.LEVEL_WARN
    assert "never seen: LO (1:2), RO (1:3)" in text and "unconfigured ids 1:5, 1:6" in text


def test_markers_present_but_always_zero_are_reported():
    s = snap(
        counters={"frames_parsed": 100, "frames_published": 100},
        markers=[("wrist", 1, 1, 100, 0), ("LO", 1, 2, 100, 100)],
    )
    assert "never visible" in dg.diagnose(s, None, 0.0)[1] and "wrist" in dg.diagnose(s, None, 0.0)[1]


def test_ok_only_while_frames_arrive():
    c = {"frames_parsed": 100, "frames_published": 100}
    level, text = dg.diagnose(snap(counters=c, seconds_since_last_frame=7.5), None, 0.0)
    assert level == dg.LEVEL_ERROR and "no frame for 7.5 s" in text
    level, text = dg.diagnose(snap(time_s=10.0), None, 0.0)  # connected for 10 s, nothing ever arrived
    assert level == dg.LEVEL_ERROR and "no datagram on udp://0.0.0.0:9090" in text


@pytest.mark.parametrize(
    "error, hint",
    [
        ("cannot connect to tcp://127.0.0.1:12345: [Errno 111] Connection refused", "is the relay running"),
        ("cannot open serial port /dev/ttyUSB0: [Errno 2] could not open port", "ls /dev/ttyUSB*"),
        ("cannot open serial port /dev/ttyUSB0: [Errno 13] Permission denied", "'dialout' group"),
        ("cannot listen on udp://0.0.0.0:9090: [Errno 98] Address already in use", "already listens"),
    ],
)
def test_not_connected_names_the_fix(error, hint):
    level, text = dg.diagnose(snap(connected=False, last_error=error), None, 0.0)
    assert level == dg.LEVEL_ERROR and text.startswith("not connected to") and hint in text


def test_frames_parsed_but_none_published_names_the_stage():
    level, text = dg.diagnose(snap(counters={"frames_parsed": 50, "time_rejections": 50}), None, 0.0)
    assert level == dg.LEVEL_ERROR and "50 time rejections" in text


def test_rate_mismatch_and_degradation_are_warnings():
    before = snap(time_s=99.0, counters={"frames_parsed": 0, "parse_errors": 0})
    now = snap(
        counters={
            "frames_parsed": 100,
            "frames_published": 100,
            "parse_errors": 20,
            "time_rejections": 2,
            "bytes_overflowed": 300,
        },
        device_rate_hz=120.0,
        last_error="bad number",
    )
    level, text = dg.diagnose(now, before, 0.0)
    assert level == dg.LEVEL_WARN
    for part in (
        "17 % of the input malformed",
        "implausible device time",
        "fell behind: 300",
        "sends 120 Hz but expected_rate_hz is 30",
    ):
        assert part in text, text


def test_guess_framing():
    a = AstrobeeFraming().encode(1.0, [1, 1], [1, 2], MM[:2])
    t = AsciiLineFraming().encode(1.0, [1, 1], [1, 2], MM[:2])
    assert dg.guess_framing(a) == "astrobee" and dg.guess_framing(t) == "ascii"
    assert dg.guess_framing(b"\xff\x00" * 10) is None and dg.guess_framing(b"") is None


def test_publish_failure_on_multicast_names_the_route_fix():
    assert "ip route add 224.0.0.0/4 dev lo" in lcm_publish_error("udpm://239.255.76.67:7667", OSError("x"))
    assert "route" not in lcm_publish_error("file:///tmp/x.lcm?mode=w", OSError("x"))


def test_driver_snapshot_tracks_markers_seen_and_ids_sent():
    import lcm

    cfg = load_config(overrides={"lcm": {"url": "memq://"}, "status": {"stdout_interval_s": 0}})
    drv = Vz4000Driver(cfg, lcm_instance=lcm.LCM("memq://"), print_fn=None)
    f = AstrobeeFraming()
    for k in range(40):
        drv.handle_bytes(f.encode(100 + k / 30, [1, 1, 1], [1, 5, 6], MM + 0.1 * k), host_time_s=100 + k / 30)
    drv.state = driver_status_t.STATE_CONNECTED
    s = drv.snapshot()
    assert [m[:4] for m in s.markers] == [("wrist", 1, 1, 40), ("LO", 1, 2, 0), ("RO", 1, 3, 0)]
    assert s.unconfigured_ids == [(1, 5), (1, 6)] and s.device_rate_hz == pytest.approx(30.0)
    level, text = drv.update_diagnosis()
    assert level == dg.LEVEL_WARN and "LO (1:2), RO (1:3)" in text and "1:5, 1:6" in text
    assert drv.status_message().diagnosis == text
