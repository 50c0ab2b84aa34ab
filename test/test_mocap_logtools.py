"""LCM log tools and the shipped log: reading, segmentation into labelled trials, CLI, lcm-logger/-logplayer."""

import copy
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
    assign_splits,
    find_duplicates,
    log_to_trials,
    read_labels_file,
    read_marker_log,
    read_sim_events,
    scan_log,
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
        np.testing.assert_allclose(np.nanmean(log.positions[tr.object][sel], axis=0), tr.objects[tr.object], atol=1e-6)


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
    # the same recording again is a duplicate: dropped with a warning
    again = cmd + ["--behaviour", "R", "--object", "LO", "--prefix", "again"]
    res = subprocess.run(again, capture_output=True, text=True, env=ENV)
    assert res.returncode == 0 and "repeats" in res.stderr and len(read_trials(out).trials) == 12
    # appended (kept on request): the first one kept
    again.append("--keep-duplicates")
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
    res = subprocess.run(
        cmd[:3] + [str(tmp_path / "other"), "--behaviour", "R"], capture_output=True, text=True, env=ENV
    )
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
    subprocess.run(
        [str(player), f"--lcm-url={url2}", "--speed=50", "-e", "VZ4000_FRAMES", str(LOG)], check=True, timeout=30
    )
    n = read_marker_log(LOG).sequence.size
    assert col.wait_for("VZ4000_FRAMES", n, timeout_s=3)
    col.stop()
    assert [f.sequence for f in col.get("VZ4000_FRAMES")] == list(range(n))


# --------------------------------------------------------------------------------------------------------------
# recording hygiene: truncated logs and motions, duplicates, labels, splits
# --------------------------------------------------------------------------------------------------------------
def copy_log(dst, keep=lambda ev, frame_time: True, src=LOG):
    """A copy of ``src`` with the events ``keep(event, device time of a frame or None)`` accepts."""
    from dmp_recognition_lcm import marker_frame_t

    out = lcm.EventLog(str(dst), "w", overwrite=True)
    for ev in lcm.EventLog(str(src), "r"):
        dev = marker_frame_t.decode(ev.data).device_time if ev.channel == "VZ4000_FRAMES" else None
        if keep(ev, dev):
            out.write_event(ev.timestamp, ev.channel, ev.data)
    out.close()
    return dst


def run_cli(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "lcm_log_to_trials"), *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )


def test_recording_cut_mid_motion_drops_the_cut_motions_with_a_warning(tmp_path, sidecar):
    first, last = sidecar["trials"][0], sidecar["trials"][-1]
    t_on = first["motion_start_device_time"] + 0.3  # the logger started while the actor moved
    t_off = last["motion_end_device_time"] - 0.3  # ... and stopped before the last motion ended
    cut = copy_log(tmp_path / "cut.lcmlog", lambda ev, d: d is None or t_on <= d <= t_off)
    ts, segments, _ = log_to_trials(read_marker_log(cut), sim_events=read_sim_events(cut))
    assert [s.truncated for s in segments][0] == "start" and segments[-1].truncated == "end"
    assert all(not s.truncated for s in segments[1:-1]) and len(segments) == 12
    assert segments[0].edge_speed > 0.05
    out = tmp_path / "trials"
    res = run_cli(cut, out, "--labels-from-sim")
    assert res.returncode == 0, res.stderr
    assert "R_LO (0.00 .. " in res.stderr and "begins mid-motion" in res.stderr and "ends mid-motion" in res.stderr
    kept = read_trials(out)
    assert len(kept.trials) == 10 and "wrote 10 trials" in res.stdout
    assert [tr.meta["sim_trial_id"] for tr in kept.trials] == [t["trial_id"] for t in sidecar["trials"][1:-1]]
    res = run_cli(cut, tmp_path / "all", "--labels-from-sim", "--keep-truncated")
    assert res.returncode == 0 and len(read_trials(tmp_path / "all").trials) == 12
    # the whole shipped recording: nothing is cut
    full, segs, _ = log_to_trials(read_marker_log(LOG), sim_events=read_sim_events(LOG))
    assert not any(s.truncated for s in segs)


def test_log_cut_mid_event_is_refused_unless_allowed(tmp_path):
    data = LOG.read_bytes()
    cut = tmp_path / "cut.lcmlog"
    cut.write_bytes(data[:-100])  # lcm.EventLog reads it without a word, one event short
    assert scan_log(LOG).ok and scan_log(LOG).events == sum(1 for _ in lcm.EventLog(str(LOG), "r"))
    scan = scan_log(cut)
    assert not scan.ok and scan.tail_bytes > 0 and scan.events == scan_log(LOG).events - 1
    out = tmp_path / "trials"
    res = run_cli(cut, out, "--labels-from-sim")
    assert res.returncode == 2 and "ends mid-event" in res.stderr and "--allow-truncated" in res.stderr
    assert not out.exists() and "Traceback" not in res.stderr
    res = run_cli(cut, out, "--labels-from-sim", "--allow-truncated")
    assert res.returncode == 0 and "warning" in res.stderr and "ends mid-event" in res.stderr
    assert len(read_trials(out).trials) == 12
    at = data.index(bytes.fromhex("EDA1DA01"), len(data) // 2)  # an event boundary
    (tmp_path / "damaged.lcmlog").write_bytes(data[:at] + b"\0" * 40 + data[at:])
    scan = scan_log(tmp_path / "damaged.lcmlog")
    assert scan.skipped_bytes == 40 and scan.events == scan_log(LOG).events and "damaged data" in scan.describe()
    res = run_cli(tmp_path / "damaged.lcmlog", tmp_path / "t2", "--labels-from-sim")
    assert res.returncode == 2 and "40 bytes of damaged data" in res.stderr


def test_duplicates_byte_identical_and_near_identical(tmp_path, log):
    out = tmp_path / "trials"
    assert run_cli(LOG, out, "--labels-from-sim").returncode == 0
    res = run_cli(LOG, out, "--labels-from-sim", "--prefix", "again")  # the same recording converted twice
    assert res.returncode == 0 and res.stderr.count("repeats vz4000_reaching_") == 12
    assert len(read_trials(out).trials) == 12 and "wrote 0 trials" in res.stdout
    res = run_cli(LOG, out, "--labels-from-sim", "--prefix", "kept", "--keep-duplicates")
    assert res.returncode == 0 and len(read_trials(out).trials) == 24
    ts, _, _ = log_to_trials(log, sim_events=read_sim_events(LOG))
    rng = np.random.default_rng(0)
    near = copy.deepcopy(ts.trials[3])
    near.trial_id, near.hand = "near", near.hand + rng.normal(0, 0.0003, near.hand.shape)  # marker noise
    far = copy.deepcopy(ts.trials[3])
    far.trial_id, far.hand = "far", far.hand + np.array([0.0, 0.01, 0.0])  # a repetition 1 cm apart
    shifted = copy.deepcopy(ts.trials[3])  # the same motion segmented one frame later
    shifted.trial_id = "shifted"
    shifted.t, shifted.hand = shifted.t[1:] - shifted.t[1], shifted.hand[1:]
    found = find_duplicates([near, far, shifted], ts.trials)
    assert [(tr.trial_id, other) for tr, other, _ in found] == [
        ("near", ts.trials[3].trial_id),
        ("shifted", ts.trials[3].trial_id),
    ]
    assert find_duplicates(ts.trials) == []  # twelve different motions


def test_labels_outside_the_model_are_refused_unless_allowed(tmp_path):
    out = tmp_path / "trials"
    model = ROOT / "test" / "data" / "model_reaching"
    res = run_cli(LOG, out, "--behaviour", "r", "--object", "LO", "--model", model)
    assert res.returncode == 2 and "label 'r' of motion 0 is not a behaviour of the model" in res.stderr
    assert "--allow-new-labels" in res.stderr and not out.exists()
    res = run_cli(LOG, out, "--behaviour", "R", "--object", "LO", "--model", model)
    assert res.returncode == 0, res.stderr
    # the folder's own behaviours are the reference without --model
    res = run_cli(LOG, out, "--behaviour", "W", "--object", "LO", "--prefix", "w", "--keep-duplicates")
    assert res.returncode == 2 and "not a behaviour of the trial folder" in res.stderr
    res = run_cli(
        LOG, out, "--behaviour", "W", "--object", "LO", "--prefix", "w", "--keep-duplicates", "--allow-new-labels"
    )
    assert res.returncode == 0 and "W" in read_trials(out).behaviours
    res = run_cli(LOG, tmp_path / "t2", "--behaviour", "R", "--model", tmp_path / "no_model")
    assert res.returncode == 2 and "cannot read the model" in res.stderr


def test_labels_from_sim_says_which_simulator_option_it_needs(tmp_path):
    frames_only = copy_log(tmp_path / "frames.lcmlog", lambda ev, d: ev.channel == "VZ4000_FRAMES")
    res = run_cli(frames_only, tmp_path / "trials", "--labels-from-sim")
    assert res.returncode == 2 and "--events-lcm-url" in res.stderr and "Traceback" not in res.stderr


def test_split_is_stratified_seeded_printed_and_keeps_earlier_assignments(tmp_path, log):
    ts, _, _ = log_to_trials(log, sim_events=read_sim_events(LOG))
    many = []
    for k in range(5):  # 10 trials per class
        for tr in ts.trials:
            c = copy.deepcopy(tr)
            c.trial_id = f"{tr.trial_id}_{k}"
            many.append(c)
    table = assign_splits(many, fractions=(0.6, 0.2, 0.2), seed=3)
    assert all((row["train"], row["validation"], row["test"]) == (6, 2, 2) for row in table.values())
    for label in table:
        assert sorted(tr.split for tr in many if tr.label == label).count("test") == 2
    again = copy.deepcopy(many)
    for tr in again:
        tr.split = None
    assign_splits(again, seed=3)
    assert [tr.split for tr in again] == [tr.split for tr in many]  # reproducible
    for tr in again:
        tr.split = None
    assign_splits(again, seed=4)
    assert [tr.split for tr in again] != [tr.split for tr in many]
    # five more per class: the old ones keep their split, the totals follow the fractions
    before = [tr.split for tr in many]
    more = copy.deepcopy(many[:30])
    for tr in more:
        tr.trial_id += "_more"
        tr.split = None
    table = assign_splits(more, many, seed=0)
    assert [tr.split for tr in many] == before
    assert all((row["train"], row["validation"], row["test"], row["new"]) == (9, 3, 3, 5) for row in table.values())
    with pytest.raises(LogToolError, match="summing to 1"):
        assign_splits(more, fractions=(0.6, 0.6, 0.2))
    # the command line prints the table and `train` finds its split
    out = tmp_path / "trials"
    res = run_cli(LOG, out, "--labels-from-sim", "--fractions", "0.5", "0", "0.5", "--seed", "1")
    assert res.returncode == 0 and "split (stratified by class, seed 1" in res.stdout
    assert "R LO: train   1  validation   0  test   1" in res.stdout
    got = read_trials(out)
    assert len(got.split("train")) == 6 and len(got.split("test")) == 6
    res = run_cli(LOG, tmp_path / "fixed", "--labels-from-sim", "--split", "test")
    assert res.returncode == 0 and {tr.split for tr in read_trials(tmp_path / "fixed").trials} == {"test"}


def test_visible_returns_between_reaches_are_skipped_before_labelling():
    from dmp_recognition.mocap.logtools import MarkerLog
    from dmp_recognition.testing.synthetic import DEFAULT_OBJECTS, DEFAULT_START, straight_reach

    start, goal = np.asarray(DEFAULT_START), np.asarray(DEFAULT_OBJECTS["LO"]) + [-0.01, -0.07, 0.0]
    parts = []
    for _ in range(3):  # reach, rest, go back, rest: the way an actor repeats a behaviour
        parts.append(straight_reach(start, goal, 0.9, 0.6, 0.0, 30.0)[1])
        parts.append(straight_reach(goal, start, 0.9, 0.6, 0.0, 30.0)[1])
    parts.append(np.repeat(start[None], 20, axis=0))
    hand = np.concatenate(parts) + np.random.default_rng(0).normal(0, 0.0002, (sum(map(len, parts)), 3))
    n = hand.shape[0]
    t = np.arange(n) / 30.0
    log = MarkerLog(
        utime=(1e15 + t * 1e6).astype(np.int64),
        device_time=t,
        sequence=np.arange(n),
        names=["wrist", "LO", "RO"],
        positions={
            "wrist": hand,
            **{o: np.repeat(np.asarray(p, dtype=float)[None], n, axis=0) for o, p in DEFAULT_OBJECTS.items()},
        },
    )
    ts, segments, skipped = log_to_trials(log, labels=[("R", "LO"), ("D", "LO"), ("L", "LO")], skip_returns=True)
    assert [tr.label for tr in ts.trials] == [("R", "LO"), ("D", "LO"), ("L", "LO")]
    assert [s.reason for s in skipped] == ["return"] * 3
    assert all(s.motion_start < r.motion_start for s, r in zip(segments, skipped))  # each reach before its return
    with pytest.raises(LogToolError, match="3 labels for 6 motions"):
        log_to_trials(log, labels=[("R", "LO"), ("D", "LO"), ("L", "LO")])  # the returns counted as motions
