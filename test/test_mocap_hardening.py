"""No single frame ends the driver: extreme device times over UDP, TCP and serial are counted and dropped."""

import os
import time

import numpy as np
import pytest

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.driver import Vz4000Driver
from dmp_recognition.mocap.framing import AsciiLineFraming
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame
from dmp_recognition.testing.mocap import RelayPeer, free_udp_port, unique_lcm_url
from dmp_recognition_lcm import driver_status_t

FRAMES, STATUS = "VZ4000_FRAMES", "VZ4000_STATUS"
WORLD = np.array([[0.1, -0.25, 0.95], [0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
BAD_TIMES = [1e308, -1e308, 1e300, 1e18, -1e18, 1e4, 2.2250738585072014e-308 * -1e10]


def config(url, kind):
    over = {"lcm": {"url": url, "status_rate_hz": 10.0}, "status": {"stdout_interval_s": 0}}
    if kind == "udp":
        over.update(
            transport={"kind": "udp", "udp": {"host": "127.0.0.1", "port": free_udp_port()}},
            framing={"kind": "astrobee"},
        )
    elif kind == "tcp":
        over.update(transport={"kind": "tcp", "tcp": {"port": 1}}, framing={"kind": "ascii"})
    else:
        over.update(transport={"kind": "serial", "serial": {"port": "/dev/null"}}, framing={"kind": "ascii"})
    return load_config(overrides=over)


def wait_until(pred, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("kind", ["udp", "tcp", "serial"])
def test_extreme_device_times_are_counted_and_dropped_and_the_driver_lives_on(kind):
    url = unique_lcm_url()
    cfg = config(url, kind)
    peer = RelayPeer(kind, cfg)
    col = LcmCollector(url, {FRAMES: decode_marker_frame, STATUS: driver_status_t.decode}).start()
    mm = cfg.calibration.to_device(WORLD) / cfg.scale_to_m
    drv = Vz4000Driver(cfg, print_fn=None).start()
    try:
        assert wait_until(lambda: drv.state == driver_status_t.STATE_CONNECTED)
        peer.connect()
        t0 = time.time() if kind == "udp" else 100.0
        peer.send_frame(t0, mm)
        assert col.wait_for(FRAMES, 1, timeout_s=5)
        for k, bad in enumerate(BAD_TIMES):
            # a bad frame, then a good one: the good one is published (never stuck behind the bad time)
            peer.send_frame(bad, mm + k + 1)
            peer.send_frame(t0 + 0.01 * (k + 1), mm + k + 0.5)
            assert col.wait_for(FRAMES, k + 2, timeout_s=5), f"no frame after device time {bad!r}"
        n_bad = len(BAD_TIMES)
        assert wait_until(lambda: drv.counters()["time_rejections"] == n_bad)
        # status messages keep coming and encode every counter (no struct.error / OverflowError)
        assert col.wait_for(STATUS, 1, timeout_s=5, predicate=lambda m: m.time_rejections == n_bad)
        assert drv._thread is not None and drv._thread.is_alive()
    finally:
        drv.stop()
        col.stop()
        peer.close()
    c = drv.counters()
    assert c["internal_errors"] == 0 and c["frames_published"] == n_bad + 1
    frames = col.get(FRAMES)
    assert all(abs(f.device_time - t0) < 1.0 for f in frames)
    assert c["frames_dropped"] < 10  # gaps only between the good frames (10 ms apart at 30 Hz: none)


@pytest.mark.parametrize("kind", ["tcp", "serial"])
def test_ascii_lines_with_extreme_numbers_never_end_the_driver(kind):
    url = unique_lcm_url()
    cfg = config(url, kind)
    peer = RelayPeer(kind, cfg)
    col = LcmCollector(url, {FRAMES: decode_marker_frame, STATUS: driver_status_t.decode}).start()
    drv = Vz4000Driver(cfg, print_fn=None).start()
    lines = [
        b"1e308 Channel1 1 2 3\n",
        b"-1e308 Channel1 1 2 3\n",
        b"1e400 Channel1 1 2 3\n",
        b"nan Channel1 1 2 3\n",
        b"5 Channel1 1e308 2 3\n",
        b"5 Channel1 inf 2 3\n",
        b"5 Channel99999 1 2 3\n",
        b"5 Channel1 -0 2 3\n",
        b"1e-320 Channel1 1 2 3\n",
        b"9" * 400 + b" Channel1 1 2 3\n",
    ]
    try:
        assert wait_until(lambda: drv.state == driver_status_t.STATE_CONNECTED)
        peer.connect()
        for line in lines:
            peer.send(line)
        # three consistent frames re-anchor the time gate whatever the bad lines left behind
        for k, t in enumerate((6.0, 6.033, 6.067)):
            peer.send(b"%.3f Channel1 %d -350 1500 Channel2 -170 -150 1150 Channel3 170 -150 1150\n" % (t, 250 + k))
        assert col.wait_for(FRAMES, 1, timeout_s=5, predicate=lambda f: f.device_time == 6.067)
        assert col.wait_for(STATUS, 1, timeout_s=5)
        assert drv._thread.is_alive()
    finally:
        drv.stop()
        col.stop()
        peer.close()
    c = drv.counters()
    assert c["internal_errors"] == 0
    # every line is accounted for: published, or rejected by the framing or the time gate
    assert c["frames_published"] + c["parse_errors"] + c["time_rejections"] + c["frames_repeated"] >= len(lines)


def test_input_queue_counts_overflow_and_marks_the_gap():
    from dmp_recognition.mocap.driver import InputQueue

    q = InputQueue(max_bytes=10)
    assert q.put(InputQueue.DATA, b"12345", 1.0) and q.put(InputQueue.DATA, b"6789", 2.0)
    assert not q.put(InputQueue.DATA, b"abc", 3.0)  # 12 > 10 bytes waiting
    assert q.overflowed_bytes == 3 and q.waiting_bytes == 9
    assert [k for k, _, _ in q.get(0.0)] == [InputQueue.DATA, InputQueue.DATA]
    assert q.put(InputQueue.DATA, b"xyz\n", 4.0)
    assert [(k, d) for k, d, _ in q.get(0.0)] == [(InputQueue.GAP, b""), (InputQueue.DATA, b"xyz\n")]
    assert q.get(0.01) == []


def test_a_gap_in_the_stream_never_joins_two_line_fragments():
    f = AsciiLineFraming()
    line = b"1.0 Channel1 250 -350 1500 Channel2 -170 -150 1150\n"
    assert f.feed(line[:30]) == []
    f.resync()  # bytes were lost here
    assert f.feed(line[30:] + line) and f.stats.frames == 1  # the tail is discarded, the next line parsed
    assert f.stats.bytes_discarded == 30 + len(line) - 30


def test_lines_the_full_pty_refused_are_all_counted_by_the_driver(tmp_path):
    """The driver's serial reader is stopped while a 1 kHz relay writes: every frame the full pty refuses
    shows in the driver's frames_dropped, none is published broken."""
    import signal

    from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
    from dmp_recognition.testing.synthetic import synthetic_trials

    url = unique_lcm_url()
    link = str(tmp_path / "vz4000")
    cfg = config(url, "serial")
    cfg.transport.serial_port = link
    cfg.expected_rate_hz = 1000.0
    ts = synthetic_trials(1, rate_hz=30.0)
    ts.trials = ts.trials[:1]
    sim = Vz4000Simulator(
        ts, cfg, mode="pty", link=link, options=SimOptions(rate_hz=1000.0, loop=True, noise_mm=0.05, transition_s=0.0)
    )
    col = LcmCollector(url, {FRAMES: decode_marker_frame}).start()
    with sim:
        drv = Vz4000Driver(cfg, print_fn=None).start()
        try:
            assert col.wait_for(FRAMES, 200, timeout_s=10)
            pump = drv.transport._proc
            assert pump is not None, "device paths are read by the reader process"
            refused_before = sim.frames_refused  # the pty may fill before the driver first reads: not a gap
            os.kill(pump.pid, signal.SIGSTOP)
            assert wait_until(lambda: sim.frames_refused > 50, timeout_s=10), "the pty never filled"
            os.kill(pump.pid, signal.SIGCONT)
            n = len(col.get(FRAMES))
            assert col.wait_for(FRAMES, n + 300, timeout_s=10)
            refused = sim.frames_refused - refused_before  # each of these lies before a frame published after it
            n = len(col.get(FRAMES))
            assert col.wait_for(FRAMES, n + 100, timeout_s=10)
            sim.stop()
            time.sleep(0.5)
        finally:
            drv.stop()
    col.stop()
    c = drv.counters()
    assert c["parse_errors"] == 0 and c["bytes_overflowed"] == 0 and c["internal_errors"] == 0, drv.framing.stats
    # counted: all the refused frames followed by a published one; never more than were refused (a refusal in
    # the last moments before the stop has no later frame to reveal it)
    assert refused > 50 and refused <= c["frames_dropped"] <= sim.frames_refused
