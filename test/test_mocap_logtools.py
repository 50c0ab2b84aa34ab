"""LCM log tools and the shipped log: reading, segmentation into labelled trials, CLI, lcm-logger/-logplayer."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

from dmp_recognition.datasets.trials import read_trials
from dmp_recognition.mocap.errors import LogToolError
from dmp_recognition.mocap.lcm_io import LcmCollector, decode_marker_frame, open_lcm
from dmp_recognition.mocap.logtools import (
    LcmLoggerProcess,
    log_to_trials,
    read_labels_file,
    read_marker_log,
    read_sim_events,
)
from dmp_recognition.testing.mocap import unique_lcm_url

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "test" / "data" / "vz4000_reaching.lcmlog"
SIDECAR = ROOT / "test" / "data" / "vz4000_reaching.json"
ENV = {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}:{os.environ.get('PYTHONPATH', '')}"}


@pytest.fixture(scope="module")
def sidecar():
    return json.loads(SIDECAR.read_text())


@pytest.fixture(scope="module")
def log():
    return read_marker_log(LOG)


def test_shipped_log_is_small_and_matches_its_sidecar(log, sidecar):
    assert LOG.stat().st_size < 1_000_000 and sidecar["bytes"] == LOG.stat().st_size
    assert len(log) == sidecar["num_frames"] and log.names == ["wrist", "LO", "RO"]
    assert list(log.sequence) == list(range(len(log)))  # nothing lost between driver and logger
    trials = sidecar["trials"]
    assert len(trials) == 12
    assert {(t["behaviour"], t["object"]) for t in trials} == {(b, o) for b in "RDL" for o in ("LO", "RO")}
    for t in trials:
        assert t["num_frames_logged"] == t["num_frames_sent"]
        assert t["last_sequence"] - t["first_sequence"] + 1 == t["num_frames_logged"]
        sel = (log.sequence >= t["first_sequence"]) & (log.sequence <= t["last_sequence"])
        np.testing.assert_allclose(log.device_time[sel][[0, -1]], [t["device_time_start"], t["device_time_end"]])
        assert t["device_time_start"] < t["motion_start_device_time"] < t["motion_end_device_time"]
    events = read_sim_events(LOG)
    assert [e["trial_id"] for e in events if e["event"] == "start"] == [t["trial_id"] for t in trials]


def test_shipped_log_reproduces_the_generated_trials(log, sidecar):
    from dmp_recognition.datasets.reaching import generate_reaching

    src = sidecar["source"]
    full = generate_reaching(seed=src["seed"])
    if json.loads(json.dumps(full.generator)) != src["generator_metadata"]:
        pytest.skip("the reaching generator changed since the log was made; run tools/make_test_log.py")
    by_id = {tr.trial_id: tr for tr in full.test}
    for t in sidecar["trials"]:
        tr = by_id[t["trial_id"]]
        assert (tr.behaviour, tr.object) == (t["behaviour"], t["object"])
        sel = (log.sequence >= t["first_sequence"]) & (log.sequence <= t["last_sequence"])
        got = log.positions["wrist"][sel]
        assert np.array_equal(np.isnan(got), np.isnan(tr.hand))  # occlusions arrive as not visible
        np.testing.assert_allclose(got, tr.hand, atol=1e-6, equal_nan=True)  # metres, world frame
        np.testing.assert_allclose(np.nanmean(log.positions[tr.object][sel], axis=0), tr.objects[tr.object],
                                   atol=1e-6)


def test_log_to_trials_labels_from_sim_events(log, sidecar):
    ts, segments, skipped = log_to_trials(log, sim_events=read_sim_events(LOG), split="test")
    assert len(ts.trials) == 12 and ts.rate_hz == 30.0 and ts.objects == ["LO", "RO"]
    assert len(segments) == 12
    for tr, ref in zip(ts.trials, sidecar["trials"]):
        assert (tr.behaviour, tr.object) == (ref["behaviour"], ref["object"]) and tr.split == "test"
        assert tr.meta["sim_trial_id"] == ref["trial_id"]
        onset = tr.meta["log_time_start"] + tr.meta["motion_start_time"]
        end = tr.meta["log_time_start"] + tr.meta["motion_end_time"]
        assert abs(onset - ref["motion_start_device_time"]) < 0.25  # 0.05 m/s crossing near the true onset
        assert abs(end - ref["motion_end_device_time"]) < 0.35
        assert tr.meta["motion_start_time"] > 0.2  # padded with rest
        np.testing.assert_allclose(np.diff(tr.t), 1 / 30, atol=1e-6)
    assert all(s.visible_fraction < 0.8 for s in skipped)  # the hidden returns between trials


def test_log_to_trials_cli_with_sidecar_labels_and_errors(tmp_path):
    out = tmp_path / "trials"
    cmd = [sys.executable, str(ROOT / "scripts" / "lcm_log_to_trials"), str(LOG), str(out)]
    res = subprocess.run(cmd + ["--labels", str(SIDECAR)], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
    ts = read_trials(out)
    assert len(ts.trials) == 12 and [tr.behaviour for tr in ts.trials][:3] == ["R", "R", "D"]
    assert "wrote 12 trials" in res.stdout
    first = [tr.label for tr in ts.trials]
    # a second recording is appended to the folder, the first one kept
    again = cmd + ["--behaviour", "R", "--object", "LO", "--prefix", "again"]
    res = subprocess.run(again, capture_output=True, text=True, env=ENV)
    assert res.returncode == 0, res.stderr
    both = read_trials(out)
    assert len(both.trials) == 24 and [tr.label for tr in both.trials[:12]] == first
    assert all(tr.label == ("R", "LO") for tr in both.trials[12:])
    # the same trial ids again: refused, nothing overwritten
    res = subprocess.run(again, capture_output=True, text=True, env=ENV)
    assert res.returncode == 2 and "already in" in res.stderr
    assert len(read_trials(out).trials) == 24
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    res = subprocess.run(cmd[:3] + [str(tmp_path / "other"), "--behaviour", "R"], capture_output=True, text=True,
                         env=ENV)
    assert res.returncode == 2 and "not empty" in res.stderr
    labels = tmp_path / "labels.txt"
    labels.write_text("# behaviour,object\nR,LO\nD RO\n")
    res = subprocess.run(cmd + ["--force", "--labels", str(labels)], capture_output=True, text=True, env=ENV)
    assert res.returncode == 2 and "2 labels for 12 motions" in res.stderr and "Traceback" not in res.stderr
    res = subprocess.run(cmd[:2] + ["--help"], capture_output=True, text=True, env=ENV)
    assert res.returncode == 0 and "--labels-from-sim" in res.stdout


def test_one_label_for_every_motion_and_label_files(log, tmp_path):
    ts, _, _ = log_to_trials(log, behaviour="D", obj="RO", id_prefix="demo")
    assert {tr.label for tr in ts.trials} == {("D", "RO")} and ts.trials[0].trial_id.startswith("demo_000")
    with pytest.raises(LogToolError, match="not among the object markers"):
        log_to_trials(log, behaviour="D", obj="MUG")
    with pytest.raises(LogToolError, match="no marker named 'elbow'"):
        log_to_trials(log, wrist="elbow")
    p = tmp_path / "l.json"
    p.write_text(json.dumps([["R", "LO"], {"behaviour": "L", "object": "RO"}]))
    assert read_labels_file(p) == [("R", "LO"), ("L", "RO")]
    p.write_text("{bad json")
    with pytest.raises(LogToolError, match="invalid JSON"):
        read_labels_file(p)
    with pytest.raises(LogToolError, match="no LCM log"):
        read_marker_log(tmp_path / "missing.lcmlog")
    with pytest.raises(LogToolError, match="no marker frames on channel 'OTHER'"):
        read_marker_log(LOG, channel="OTHER")


def test_lcm_logger_records_and_logplayer_replays(tmp_path):
    url = unique_lcm_url()
    path = tmp_path / "rec.lcmlog"
    lc = open_lcm(url)
    with LcmLoggerProcess(url, path):
        for k in range(5):
            lc.publish("X", bytes([k]) * 10)
        time.sleep(0.3)
    events = [(e.channel, e.data) for e in lcm.EventLog(str(path), "r")]
    assert events == [("X", bytes([k]) * 10) for k in range(5)]
    # replay the shipped log quickly onto a private URL
    url2 = unique_lcm_url()
    col = LcmCollector(url2, {"VZ4000_FRAMES": decode_marker_frame}).start()
    player = Path(lcm.LCM_BIN_DIR) / "lcm-logplayer"
    subprocess.run([str(player), f"--lcm-url={url2}", "--speed=50", "-e", "VZ4000_FRAMES", str(LOG)], check=True,
                   timeout=30)
    n = read_marker_log(LOG).sequence.size
    assert col.wait_for("VZ4000_FRAMES", n, timeout_s=3)
    col.stop()
    assert [f.sequence for f in col.get("VZ4000_FRAMES")] == list(range(n))
