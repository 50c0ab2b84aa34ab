"""Simulator -> driver -> LCM subscriber, end to end, on private LCM URLs (one per test)."""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.driver import Vz4000Driver
from dmp_recognition.mocap.errors import LcmOpenError, TransportError
from dmp_recognition.mocap.framing import AstrobeeFraming
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame
from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator
from dmp_recognition.testing.mocap import free_tcp_port, free_udp_port, unique_lcm_url
from dmp_recognition.testing.synthetic import synthetic_trials
from dmp_recognition_lcm import driver_status_t

ROOT = Path(__file__).resolve().parents[1]
FRAMES, STATUS = "VZ4000_FRAMES", "VZ4000_STATUS"


def driver_config(url, kind, **extra):
    over = {"lcm": {"url": url}, "status": {"stdout_interval_s": 0}}
    if kind == "udp":
        over.update(
            transport={"kind": "udp", "udp": {"host": "127.0.0.1", "port": free_udp_port()}},
            framing={"kind": "astrobee"},
        )
    elif kind == "tcp":
        over.update(transport={"kind": "tcp", "tcp": {"port": 1}}, framing={"kind": "ascii"})
    else:
        over.update(transport={"kind": "serial", "serial": {"port": kind}}, framing={"kind": "ascii"})
    for k, v in extra.items():
        over.setdefault(k, {}).update(v) if isinstance(v, dict) else over.__setitem__(k, v)
    return load_config(overrides=over)


def script_env():
    return {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}:{os.environ.get('PYTHONPATH', '')}"}


def collector(url):
    return LcmCollector(url, {FRAMES: decode_marker_frame, STATUS: driver_status_t.decode}).start()


def wait_connected(driver, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if driver.state == driver_status_t.STATE_CONNECTED:
            return
        time.sleep(0.01)
    raise AssertionError("driver did not connect")


def trials(n=2, rate=30.0):
    ts = synthetic_trials(1, rate_hz=rate, duration_s=0.6, rest_s=0.2)
    ts.trials = ts.trials[:n]
    return ts


def check_positions(sim, frames, tol):
    """Every received trial frame carries the world positions the simulator streamed for its device time."""
    planned = {round(t, 4): (w, i) for _, t, w, i in sim.planned_frames()}
    checked = 0
    for f in frames:
        w, i = planned[round(f.device_time, 4)]
        if i is None:
            continue
        assert f.names == sim.marker_names
        np.testing.assert_allclose(f.position[f.visible], w[f.visible], atol=tol)
        checked += 1
    return checked


def test_udp_astrobee_end_to_end_positions_in_metres():
    url = unique_lcm_url()
    # no hidden transition between trials (static frames would be relay repeats: Astrobee has no tracker time),
    # so the jump between trials must pass the gate
    cfg = driver_config(url, "udp", hygiene={"jump_gate": {"enabled": False}})
    col = collector(url)
    with Vz4000Driver(cfg, print_fn=None) as drv:
        wait_connected(drv)
        sim = Vz4000Simulator(
            trials(),
            cfg,
            mode="udp",
            host="127.0.0.1",
            port=cfg.transport.udp_port,
            options=SimOptions(speed=4.0, astrobee_time="device", rest_s=0.4, transition_s=0.0),
        )
        with sim:
            assert sim.wait_done(10)
        assert col.wait_for(FRAMES, sim.frames_sent, timeout_s=2)
    col.stop()
    frames = col.get(FRAMES)
    assert len(frames) == sim.frames_sent and [f.sequence for f in frames] == list(range(len(frames)))
    n_trial = sum(w.shape[0] for w in sim.expected_world())
    assert check_positions(sim, frames, tol=1e-9) == n_trial  # float64 datagrams: exact up to rounding
    assert all(f.frame_id == "world" and f.visible.all() for f in frames)


def test_tcp_ascii_end_to_end_and_status():
    url = unique_lcm_url()
    cfg = driver_config(url, "tcp")
    col = collector(url)
    lines = []
    sim = Vz4000Simulator(trials(), cfg, mode="tcp", port=0, options=SimOptions(speed=2.0, rest_s=0.4))
    sim.start()
    cfg.transport.tcp_port = sim.port
    cfg.stdout_interval_s = 0.5
    with Vz4000Driver(cfg, print_fn=lines.append):
        assert sim.wait_done(10)
        assert col.wait_for(STATUS, 2, timeout_s=3)
    sim.stop()
    col.stop()
    frames = col.get(FRAMES)
    assert check_positions(sim, frames, tol=1e-6) > 40  # 3 decimals of mm
    np.testing.assert_allclose(np.diff([f.device_time for f in frames]), 1 / 30, atol=1e-5)
    status = col.get(STATUS)
    rates = np.diff([s.utime for s in status]) * 1e-6
    assert np.all((rates > 0.8) & (rates < 1.2))  # 1 Hz
    s = status[-1]
    assert s.connection_state == driver_status_t.STATE_CONNECTED and s.source.startswith("tcp://127.0.0.1")
    assert s.frames_published >= len(frames) - 30 and s.parse_errors == 0 and s.reconnects == 0
    assert 45 < max(m.publish_rate_hz for m in status) < 80  # 2x real time at 30 Hz
    status_lines = [x for x in lines if "| published" in x]
    assert len(status_lines) >= 2 and "parse errors 0" in status_lines[-1]


def test_tcp_server_killed_and_restarted_resumes_within_1_s():
    url = unique_lcm_url()
    cfg = driver_config(url, "tcp")
    col = collector(url)
    opts = SimOptions(loop=True)
    sim = Vz4000Simulator(trials(), cfg, mode="tcp", port=0, options=opts).start()
    port = sim.port
    cfg.transport.tcp_port = port
    drv = Vz4000Driver(cfg, print_fn=None).start()
    assert col.wait_for(FRAMES, 10, timeout_s=3)
    sim.stop()  # server and connections gone
    time.sleep(1.5)  # the driver backs off to its cap meanwhile
    n_before = len(col.get(FRAMES))
    sim2 = Vz4000Simulator(trials(), cfg, mode="tcp", port=port, options=opts).start()
    t_restart = time.time()
    assert col.wait_for(FRAMES, n_before + 1, timeout_s=3)
    first_new = col.receive_times[FRAMES][n_before]
    assert first_new - t_restart < 1.0
    time.sleep(0.2)
    drv.stop()
    sim2.stop()
    col.stop()
    assert drv.reconnects == 1 and drv.counters()["frames_published"] > n_before


def test_pty_serial_disconnects_and_reconnects(tmp_path):
    url = unique_lcm_url()
    link = str(tmp_path / "vz4000")
    cfg = driver_config(url, link)
    col = collector(url)
    sim = Vz4000Simulator(
        trials(),
        cfg,
        mode="pty",
        link=link,
        options=SimOptions(speed=2.0, disconnect_every_s=0.6, disconnect_for_s=0.3),
    )
    with sim, Vz4000Driver(cfg, print_fn=None) as drv:
        assert sim.wait_done(15)
        time.sleep(0.2)
    col.stop()
    kinds = [e.kind for e in sim.events]
    assert kinds.count("down") >= 2 and kinds.count("up") >= 2
    assert drv.reconnects >= 2
    frames = col.get(FRAMES)
    assert check_positions(sim, frames, tol=1e-6) > 30


def test_udp_datagram_of_wrong_size_is_counted_and_dropped():
    url = unique_lcm_url()
    cfg = driver_config(url, "udp")
    col = collector(url)
    f = AstrobeeFraming()
    mm = cfg.calibration.to_device(np.array([[0.1, -0.25, 0.95], [0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])) * 1e3
    with Vz4000Driver(cfg, print_fn=None) as drv, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        wait_connected(drv)
        target = ("127.0.0.1", cfg.transport.udp_port)
        s.sendto(f.encode(1.0, [1, 1, 1], [1, 2, 3], mm), target)
        s.sendto(f.encode(1.0333, [1, 1, 1], [1, 2, 3], mm + 1)[:-1], target)  # 127 bytes: wrong size
        s.sendto(f.encode(1.0667, [1, 1, 1], [1, 2, 3], mm + 2), target)
        assert col.wait_for(FRAMES, 2, timeout_s=2)
        assert col.wait_for(STATUS, 1, timeout_s=2, predicate=lambda m: m.parse_errors == 1)
    col.stop()
    frames = col.get(FRAMES)
    assert [round(fr.device_time, 4) for fr in frames] == [1.0, 1.0667]
    st = [m for m in col.get(STATUS) if m.parse_errors == 1][-1]
    assert st.frames_published == 2 and st.frames_parsed == 2 and "8 + 40 n" in st.last_error
    assert drv.framing.stats.error_kinds == {"wrong_size": 1}


@pytest.mark.parametrize("mode", ["udp", "tcp"])
def test_faults_are_counted_and_never_published(mode):
    url = unique_lcm_url()
    cfg = driver_config(url, mode)
    col = collector(url)
    opts = SimOptions(
        speed=3.0,
        seed=3,
        noise_mm=0.05,
        rest_s=0.4,
        transition_s=0.0,
        drop_prob=0.05,
        repeat_prob=0.2,
        half_prob=0.1,
        corrupt_prob=0.1,
        astrobee_time="device",
        record_send_times=True,
        wait_for_client=True,
    )
    port = cfg.transport.udp_port if mode == "udp" else 0
    sim = Vz4000Simulator(trials(3), cfg, mode=mode, host="127.0.0.1", port=port, options=opts)
    if mode == "tcp":
        sim.start()
        cfg.transport.tcp_port = sim.port
    drv = Vz4000Driver(cfg, print_fn=None).start()
    wait_connected(drv)
    if mode == "udp":
        sim.start()
    assert sim.wait_done(15)
    time.sleep(0.3)
    drv.stop()
    sim.stop()
    col.stop()
    c = drv.counters()
    assert sim.frames_corrupted > 5 and sim.repeats_sent > 10 and sim.halves_sent > 5
    assert c["parse_errors"] == sim.frames_corrupted
    assert c["frames_repeated"] == sim.repeats_sent
    # A half-updated frame is recognised against the frame before it. When that one was lost, the stale values
    # are new to the driver: the half frame is published, and the next frame or two are judged against it.
    detectable = [t for t, prev_ok in sim.half_log if prev_ok]
    undetectable = {round(t + j / 30, 4) for t, prev_ok in sim.half_log if not prev_ok for j in range(3)}
    assert len(detectable) * 0.8 <= c["frames_half_updated"] <= sim.halves_sent + len(undetectable)
    assert c["frames_dropped"] >= sim.frames_lost - sim.frames_corrupted
    sent = {round(t, 4): mm for t, _, mm in sim.send_log}
    frames = col.get(FRAMES)
    assert len(frames) == c["frames_published"]
    checked = 0
    for f in frames[3:]:  # every published frame is one the simulator sent complete and intact
        if round(f.device_time, 4) in undetectable:
            continue
        checked += 1
        mm = sent[round(f.device_time, 4)]
        world = cfg.calibration.to_world(mm * 1e-3)
        np.testing.assert_allclose(f.position[f.visible], world[f.visible], atol=1e-6)
    assert checked > 0.8 * len(frames)


def test_garbage_stream_is_bounded_and_resynchronised():
    url = unique_lcm_url()
    cfg = driver_config(url, "tcp", framing={"ascii": {"max_line_bytes": 4096}})
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    cfg.transport.tcp_port = server.getsockname()[1]
    col = collector(url)
    with Vz4000Driver(cfg, print_fn=None) as drv:
        conn, _ = server.accept()
        rng = np.random.default_rng(0)
        for _ in range(100):  # 1 MB without a newline
            conn.sendall(rng.integers(11, 256, 10_000, dtype=np.uint8).tobytes())
            assert drv.framing.buffered_bytes <= 4096
        conn.sendall(b"\n1.0 Channel1 250 -350 1500 Channel2 -170 -150 1150 Channel3 170 -150 1150\n")
        assert col.wait_for(FRAMES, 1, timeout_s=2)
        conn.close()
    server.close()
    col.stop()
    assert drv.framing.stats.bytes_discarded >= 1_000_000
    f = col.get(FRAMES)[0]
    np.testing.assert_allclose(f.position_of("wrist"), [0.1, -0.25, 0.95], atol=1e-9)


def test_lcm_url_that_cannot_open_gives_a_clear_message():
    cfg = driver_config("udpm://1.2.3.4:7667?ttl=0", "udp")
    with pytest.raises(LcmOpenError, match=r"ip route add 224\.0\.0\.0/4 dev lo"):
        Vz4000Driver(cfg)
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "vz4000_driver"),
            "--lcm-url",
            "udpm://1.2.3.4:7667?ttl=0",
            "--duration",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=30,
        env=script_env(),
    )
    assert out.returncode == 3
    assert "ip route add 224.0.0.0/4 dev lo" in out.stderr and "Traceback" not in out.stderr


def test_driver_script_end_to_end():
    url = unique_lcm_url()
    cfg = load_config()
    sim = Vz4000Simulator(trials(1), cfg, mode="tcp", port=free_tcp_port(), options=SimOptions(loop=True))
    sim.start()
    col = collector(url)
    env = script_env()
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "vz4000_driver"),
            "--source",
            f"tcp://127.0.0.1:{sim.port}",
            "--framing",
            "ascii",
            "--lcm-url",
            url,
            "--status-interval",
            "0.5",
            "--duration",
            "2.5",
        ],
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
    )
    sim.stop()
    col.stop()
    assert out.returncode == 0, out.stderr
    assert "connected: tcp://127.0.0.1" in out.stdout and out.stdout.count("| published") >= 3
    frames = col.get(FRAMES)
    assert len(frames) > 20 and frames[0].names == ["wrist", "LO", "RO"]
    assert len(col.get(STATUS)) >= 1
    help_out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "vz4000_driver"), "--help"], capture_output=True, text=True, env=env
    )
    assert help_out.returncode == 0 and "--source" in help_out.stdout


def test_reconnect_attempts_back_off_exponentially_to_the_cap_and_status_continues():
    url = unique_lcm_url()
    cfg = driver_config(url, "tcp", transport={"reconnect": {"initial_s": 0.05, "max_s": 0.4, "factor": 2.0}})
    col = collector(url)
    drv = Vz4000Driver(cfg, print_fn=None)
    attempts = []

    def refuse():
        attempts.append(time.monotonic())
        raise TransportError("connection refused (test)")

    drv.transport.open = refuse
    drv.start()
    time.sleep(2.2)
    drv.stop()
    col.stop()
    gaps = np.diff(attempts)
    np.testing.assert_allclose(gaps[:5], [0.05, 0.1, 0.2, 0.4, 0.4], atol=0.04)
    assert gaps.max() < 0.45
    status = col.get(STATUS)
    assert len(status) >= 2 and all(s.connection_state != driver_status_t.STATE_CONNECTED for s in status)
    assert "connection refused (test)" in status[-1].last_error


def _fed_driver(kind, frame_indices, rate=100.0):
    """A driver (not started) fed one frame per device-time index (at ``rate`` Hz) through handle_bytes."""
    from dmp_recognition.mocap.framing import AsciiLineFraming

    drv = Vz4000Driver(driver_config("memq://", kind, expected_rate_hz=rate), print_fn=None)
    enc = AstrobeeFraming() if kind == "udp" else AsciiLineFraming()
    base = np.array([[100.0, 200.0, 300.0], [400.0, 500.0, 600.0], [700.0, 800.0, 900.0]])
    for k in frame_indices:
        t = k / rate
        drv.handle_bytes(enc.encode(t, [1, 1, 1], [1, 2, 3], base + 0.1 * k), host_time_s=1000.0 + t)
    return drv


def _lost_by_index(frame_indices):
    """Frames never received between the first and the last device time (the fault bench's definition)."""
    got = set(frame_indices)
    return max(got) - min(got) + 1 - len(got)


def test_a_stream_resuming_behind_after_a_reconnection_counts_no_stretch_twice():
    # 0..9, an outage (10..59 lost), 60..69, then the stream resumes behind: a stretch already published (62..66)
    # and one inside the outage (40..45), then on (70..79); counting step by step counted 40..69 again
    idx = [*range(10), *range(60, 70), *range(62, 67), *range(40, 46), *range(70, 80)]
    drv = _fed_driver("tcp", idx)
    c = drv.counters()
    assert c["frames_published"] == len(idx)
    assert c["frames_dropped"] == _lost_by_index(idx) == 44


def test_reordered_datagrams_are_not_counted_lost():
    idx = [0, 1, 3, 2, 4, 5, 9, 6, 7, 8, 10, 12, 11, 11, 13, 20]  # 11 twice: a relay resend is one frame
    drv = _fed_driver("udp", idx)
    assert drv.counters()["frames_dropped"] == _lost_by_index(idx) == 6
