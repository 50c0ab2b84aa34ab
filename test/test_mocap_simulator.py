"""Device simulator: timeline, markers and calibration, events (callback and LCM side channel), CLI."""

import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dmp_recognition.datasets.trials import Trial, TrialSet, write_trials
from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.errors import SimulatorError
from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming
from dmp_recognition.mocap.lcm_io import LcmCollector
from dmp_recognition.mocap.processing import FrameProcessor
from dmp_recognition.mocap.simulator import SimOptions, Vz4000Simulator, resample_trial
from dmp_recognition.testing.mocap import free_udp_port, unique_lcm_url
from dmp_recognition.testing.synthetic import synthetic_trials
from dmp_recognition_lcm import sim_trial_event_t

ROOT = Path(__file__).resolve().parents[1]


def small_set(n=2):
    ts = synthetic_trials(1, duration_s=0.5, rest_s=0.1)
    ts.trials = ts.trials[:n]
    return ts


def recv_datagrams(sock, timeout_s=3.0, until=None):
    out, end = [], time.monotonic() + timeout_s
    sock.settimeout(0.1)
    while time.monotonic() < end:
        try:
            out.append(sock.recv(65535))
        except TimeoutError:
            if until is not None and until():
                break
    return out


def test_udp_stream_applies_inverse_calibration_and_mm():
    cfg = load_config()
    ts = small_set(1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        sim = Vz4000Simulator(
            ts,
            cfg,
            mode="udp",
            port=rx.getsockname()[1],
            options=SimOptions(speed=8.0, rest_s=0.2, transition_s=0.0, rest_noise_mm=0.0, astrobee_time="device"),
        )
        with sim:
            data = recv_datagrams(rx, until=lambda: sim.done)
    f = AstrobeeFraming()
    frames = [f.parse(d) for d in data]
    assert len(frames) == sim.frames_sent == len(sim.planned_frames())
    assert all(fr.keys() == [(1, 1), (1, 2), (1, 3)] for fr in frames)
    proc = FrameProcessor(cfg)
    planned = sim.planned_frames()
    for fr, (_, t, world, _) in zip(frames, planned):
        assert fr.device_time == pytest.approx(t)
        np.testing.assert_allclose(cfg.calibration.to_world(fr.xyz_mm * 1e-3), world, atol=1e-12)
    # and the driver's processing recovers the trial in world metres
    trial_frames = [fr for fr, p in zip(frames, planned) if p[3] == 0]
    hand = np.array([proc.process(fr, 0.0).position_of("wrist") for fr in trial_frames])
    np.testing.assert_allclose(hand, ts.trials[0].hand, atol=1e-12)


def test_timeline_events_and_current_trial():
    ts = small_set(3)
    seen = []
    sim = Vz4000Simulator(
        ts, load_config(), mode="tcp", port=0, on_event=seen.append, options=SimOptions(speed=10.0, rest_s=0.3)
    )
    currents = []
    with sim:
        while not sim.wait_done(0.01):
            currents.append(sim.current_trial)
    kinds = [(e.kind, e.trial_index) for e in seen]
    assert kinds == [
        ("listening", -1),
        ("start", 0),
        ("end", 0),
        ("start", 1),
        ("end", 1),
        ("start", 2),
        ("end", 2),
        ("done", -1),
    ]
    assert seen[0].detail["port"] == sim.port
    starts = [e for e in seen if e.kind == "start"]
    assert [e.trial_id for e in starts] == [tr.trial_id for tr in ts.trials]
    assert [(e.behaviour, e.object) for e in starts] == [tr.label for tr in ts.trials]
    assert all(e.num_frames == tr.t.shape[0] for e, tr in zip(starts, ts.trials))
    assert {0, 1, 2} <= set(c for c in currents if c is not None) and None in currents
    ev = json.loads(starts[0].to_json())
    assert ev["event"] == "start" and ev["trial_id"] == ts.trials[0].trial_id


def test_rest_and_transition_between_trials():
    ts = small_set(2)
    sim = Vz4000Simulator(ts, load_config(), mode="udp", port=9, options=SimOptions(rest_s=1.0, transition_s=0.2))
    planned = sim.planned_frames()
    idx = [p[3] for p in planned]
    lead = idx.index(0)
    assert lead == 15  # rest_s / 2 at 30 Hz
    gap = [p for p in planned if p[3] is None][lead:]
    hidden = [p for p in gap if np.isnan(p[2][0]).all()]
    assert len(hidden) == 6  # transition_s at 30 Hz, wrist only
    assert all(np.isfinite(p[2][1:]).all() for p in hidden)
    assert len(planned) == 15 + ts.trials[0].t.size + 30 + ts.trials[1].t.size + 15
    np.testing.assert_allclose(np.diff([p[1] for p in planned]), 1 / 30)


def test_resample_rate_and_occlusions():
    t = np.arange(7) / 30
    hand = np.column_stack([t, 2 * t, np.ones(7)])
    hand[3] = np.nan
    tr = Trial(t=t, hand=hand, objects={"LO": np.zeros(3)}, trial_id="x")
    out = resample_trial(tr, 60.0, ["wrist", "LO"])
    assert out.shape == (13, 2, 3)
    np.testing.assert_allclose(out[1, 0], [0.5 / 30, 1 / 30, 1.0])
    assert np.isnan(out[5:8, 0]).all() and np.isfinite(out[[4, 8], 0]).all()  # around the occluded sample
    np.testing.assert_array_equal(resample_trial(tr, 30.0, ["wrist", "LO"])[:, 0], hand)


def test_lcm_side_channel_and_trial_folder(tmp_path):
    ts = small_set(2)
    write_trials(tmp_path / "trials", ts)
    url = unique_lcm_url()
    col = LcmCollector(url, {"VZ4000_SIM_TRIALS": sim_trial_event_t.decode}).start()
    sim = Vz4000Simulator.from_folder(
        tmp_path / "trials",
        split="test",
        limit=2,
        config=load_config(),
        mode="udp",
        port=free_udp_port(),
        options=SimOptions(speed=10.0),
        events_lcm=url,
    )
    with sim:
        assert sim.wait_done(5)
        assert col.wait_for("VZ4000_SIM_TRIALS", 5, timeout_s=2)
    col.stop()
    msgs = col.get("VZ4000_SIM_TRIALS")
    assert [(m.event, m.trial_index) for m in msgs] == [
        ("start", 0),
        ("end", 0),
        ("start", 1),
        ("end", 1),
        ("done", -1),
    ]
    assert msgs[0].trial_id == ts.trials[0].trial_id and msgs[0].num_trials == 2
    assert msgs[1].device_time - msgs[0].device_time == pytest.approx((ts.trials[0].t.size - 1) / 30)


def test_ascii_pair_ids_and_device_time_wrap():
    ts = small_set(1)
    cfg = load_config()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        sim = Vz4000Simulator(
            ts,
            cfg,
            mode="udp",
            framing="ascii",
            port=rx.getsockname()[1],
            options=SimOptions(speed=10.0, ascii_id_style="pair", device_time_wrap=0.5),
        )
        with sim:
            data = recv_datagrams(rx, until=lambda: sim.done)
    assert data[0].split()[1] == b"1:1"
    f = AsciiLineFraming()
    times = [f.feed_datagram(d)[0].device_time for d in data]
    assert max(times) < 0.5 and min(np.diff(times)) < 0  # wrapped
    cfg.framing.time_wrap_period = 0.5
    proc = FrameProcessor(cfg)
    unwrapped = [proc.process(f.feed_datagram(d)[0], 0.0).device_time for d in data]
    np.testing.assert_allclose(np.diff(unwrapped), 1 / 30, atol=2e-6)


def test_invalid_inputs_are_clear_errors():
    cfg = load_config()
    flat = Trial(t=np.arange(3) / 30, hand=np.zeros((3, 2)), objects={}, trial_id="flat")
    with pytest.raises(SimulatorError, match="3-D"):
        Vz4000Simulator([flat], cfg)
    odd = Trial(t=np.arange(3) / 30, hand=np.zeros((3, 3)), objects={"MUG": np.zeros(3)}, trial_id="odd")
    with pytest.raises(SimulatorError, match="MUG"):
        Vz4000Simulator([odd], cfg)
    with pytest.raises(SimulatorError, match="mode 'udp'"):
        Vz4000Simulator(small_set(1), cfg, mode="tcp", framing="astrobee")
    with pytest.raises(SimulatorError, match="drop_prob"):
        Vz4000Simulator(small_set(1), cfg, options=SimOptions(drop_prob=1.5))
    with pytest.raises(SimulatorError, match="no trials"):
        Vz4000Simulator(TrialSet(trials=[], objects=[], behaviours=[]), cfg)
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    with pytest.raises(SimulatorError, match="cannot listen"):
        Vz4000Simulator(small_set(1), cfg, mode="tcp", port=busy.getsockname()[1]).start()
    busy.close()


def test_sim_script_streams_udp_and_reports_events(tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}:{os.environ.get('PYTHONPATH', '')}"}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        proc = subprocess.Popen(
            [
                sys.executable,
                str(ROOT / "scripts" / "vz4000_sim"),
                "--synthetic",
                "1",
                "--limit",
                "1",
                "--mode",
                "udp",
                "--port",
                str(rx.getsockname()[1]),
                "--speed",
                "10",
                "--events-jsonl",
                "-",
            ],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        data = recv_datagrams(rx, timeout_s=10, until=lambda: proc.poll() is not None)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    events = [json.loads(line) for line in out.splitlines()]
    assert [e["event"] for e in events] == ["start", "end", "done"]
    assert len(data) > 40 and all((len(d) - 8) % 40 == 0 for d in data)
    assert math.isclose(len(data), events[0]["num_frames"] + 30, abs_tol=2)
    bad = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "vz4000_sim"), str(tmp_path)], capture_output=True, text=True, env=env
    )
    assert bad.returncode == 2 and "manifest" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize(
    "argv, text",
    [
        (["--port", "99999"], "port must be in 0..65535"),
        (["--speed", "inf"], "speed must be a finite number"),
        (["--noise-mm", "nan"], "noise_mm must be a finite number"),
        (["--drop-prob", "2"], "drop_prob must be in [0, 1]"),
        (["--config", "/nonexistent/vz4000.yaml"], "no such file"),
    ],
)
def test_sim_cli_bad_options_are_one_line_errors_with_exit_2(argv, text, capsys):
    from dmp_recognition.mocap.simulator import main

    try:
        code = main(["--synthetic", "1", "--mode", "udp", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and text in err[-1] and err[-1].startswith("vz4000_sim: error: ")
