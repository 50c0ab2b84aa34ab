"""Operator console: recording the next motion from the LCM marker stream into a trial folder."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from dmp_recognition.console.recording import (
    DemonstrationRecorder,
    MotionCapture,
    RecorderSettings,
    RecordingError,
    append_trial,
)
from dmp_recognition.console.state import ConsoleState
from dmp_recognition.datasets.trials import Trial, TrialSet, read_trials, write_trials
from dmp_recognition.testing.mocap import unique_lcm_url
from dmp_recognition.testing.recognizer_testing import frame_message
from dmp_recognition.testing.synthetic import DEFAULT_OBJECTS, DEFAULT_START, straight_reach

RATE = 30.0
T0_US = 1_700_000_000_000_000


def reach_frames(end=None, duration=1.0, rest_before=1.5, rest_after=1.0, t0=0.0, seq0=0, hide=()):
    """marker_frame_t messages of one straight reach between rests (wrist hidden at indices ``hide``)."""
    end = np.asarray(DEFAULT_OBJECTS["LO"]) + (-0.01, -0.07, 0.0) if end is None else np.asarray(end)
    t, x = straight_reach(DEFAULT_START, end, duration, rest_before, rest_after, RATE)
    rng = np.random.default_rng(1)
    x = x + rng.normal(0, 0.0003, x.shape)
    out = []
    for k in range(t.shape[0]):
        wrist = np.full(3, np.nan) if k in hide else x[k]
        markers = {"wrist": wrist, "LO": DEFAULT_OBJECTS["LO"], "RO": DEFAULT_OBJECTS["RO"]}
        out.append(frame_message(seq0 + k, T0_US + int((t0 + t[k]) * 1e6), t0 + t[k], markers))
    return out


def feed(capture, msgs):
    events = []
    for m in msgs:
        pos = np.asarray(m.position, dtype=float).reshape(-1, 3)
        events += capture.push(m.utime, m.device_time, m.sequence, list(m.name), pos, list(m.visible), m.encode())
    return events


def test_capture_records_the_next_motion_as_a_trial():
    s = RecorderSettings(pad=0.5)
    cap = MotionCapture(s, "R", "LO")
    events = feed(cap, reach_frames(hide={10, 11}))
    assert events == ["ready", "onset", "end", "complete"]
    res = cap.result("x.lcmlog")
    tr = res.trial
    assert (tr.behaviour, tr.object, tr.split) == ("R", "LO", None)  # the split is assigned by append_trial
    assert res.rate_hz == pytest.approx(RATE)
    assert tr.hand.shape[1] == 3 and set(tr.objects) == {"LO", "RO"}
    np.testing.assert_allclose(tr.objects["LO"], DEFAULT_OBJECTS["LO"])
    # the minimum-jerk reach moves faster than 0.05 m/s for most of its 1 s; rests are padded by 0.5 s
    assert 0.6 < res.motion_duration <= 1.05
    assert tr.meta["motion_start_time"] == pytest.approx(0.5, abs=1 / RATE)
    assert tr.t[-1] - tr.t[0] == pytest.approx(res.motion_duration + 1.0, abs=2.5 / RATE)
    assert tr.meta["source_log"] == "x.lcmlog" and tr.meta["recorded_by"] == "dmp_recognition.console"
    # the hand ends beside the object, as the reach does
    end = np.asarray(DEFAULT_OBJECTS["LO"]) + (-0.01, -0.07, 0.0)
    assert np.linalg.norm(tr.hand[-1] - end) < 0.005
    assert feed(cap, reach_frames(t0=10.0)) == []  # complete: later frames are ignored


def test_capture_ignores_a_twitch_and_keeps_only_the_pre_roll():
    s = RecorderSettings(min_motion=0.3, pre_roll=1.0)
    cap = MotionCapture(s, "L", "RO")
    # a 0.15 s twitch of 3 cm: above the speed threshold, too short for a motion
    twitch = reach_frames(end=np.asarray(DEFAULT_START) + (0.03, 0, 0), duration=0.15, rest_before=1.0, rest_after=1.0)
    events = feed(cap, twitch)
    assert events == ["ready", "onset", "too_short"] and cap.phase == "waiting"
    assert cap.rows[-1].t - cap.rows[0].t <= 1.0 + 1e-9
    events = feed(
        cap, reach_frames(end=np.asarray(DEFAULT_OBJECTS["RO"]) + (-0.01, 0.07, 0.0), t0=2.2, seq0=len(twitch))
    )
    assert events[-1] == "complete"
    assert cap.result().trial.label == ("L", "RO")


def test_capture_waits_for_a_rest_before_the_next_motion():
    """Started in the middle of a motion, the recording skips it and takes the next one."""
    cap = MotionCapture(RecorderSettings(), "D", "LO")
    first = reach_frames(rest_before=0.5, rest_after=1.0)
    events = feed(cap, first[int(0.9 * RATE) :])  # starts 0.4 s into the first reach
    assert events == ["ready"] and cap.phase == "waiting"
    end = np.asarray(DEFAULT_OBJECTS["LO"]) + (-0.07, 0.0, 0.0)
    events = feed(cap, reach_frames(end=end, t0=5.0, seq0=500))
    # the jump back to the start pose looks like a twitch (ignored); then the reach
    assert events[-3:] == ["onset", "end", "complete"] and set(events[:-3]) <= {"onset", "too_short"}
    tr = cap.result().trial
    assert tr.t[0] >= 0.0 and tr.meta["log_time_start"] >= 5.0  # nothing of the first motion
    assert np.linalg.norm(tr.hand[-1] - end) < 0.005


def test_capture_gives_up_on_endless_motion_and_bad_labels():
    cap = MotionCapture(RecorderSettings(max_motion=0.5), "R", "LO")
    assert "failed" in feed(cap, reach_frames(duration=2.0))
    assert "more than 0.5 s" in cap.error
    with pytest.raises(RecordingError, match="no complete motion"):
        cap.result()
    with pytest.raises(RecordingError, match="not an object marker"):
        MotionCapture(RecorderSettings(), "R", "TABLE")
    with pytest.raises(RecordingError, match="needs a behaviour"):
        MotionCapture(RecorderSettings(), "", "LO")


def small_trial(label=("R", "LO"), objects=("LO", "RO"), n=20):
    t = np.arange(n) / RATE
    return Trial(
        t=t,
        hand=np.zeros((n, 3)) + t[:, None],
        objects={o: np.ones(3) for o in objects},
        behaviour=label[0],
        object=label[1],
        split="train",
    )


def test_append_trial_creates_and_extends_a_folder(tmp_path):
    folder = tmp_path / "trials"
    tid, n = append_trial(folder, small_trial(), RATE, ["LO", "RO"])
    assert (tid, n) == ("rec_R_LO_001", 1)
    tid, n = append_trial(folder, small_trial(), RATE, ["LO", "RO"])
    assert (tid, n) == ("rec_R_LO_002", 2)
    tid, n = append_trial(folder, small_trial(("D", "RO")), RATE * 1.01, ["RO", "LO"])
    assert (tid, n) == ("rec_D_RO_001", 3)
    ts = read_trials(folder)
    assert [t.trial_id for t in ts.trials] == ["rec_R_LO_001", "rec_R_LO_002", "rec_D_RO_001"]
    assert ts.behaviours == ["R", "D"] and ts.objects == ["LO", "RO"]
    np.testing.assert_allclose(ts.trials[2].hand, small_trial().hand, atol=1e-8)


def test_append_trial_assigns_stratified_seeded_splits(tmp_path):
    def record(folder, labels, seed=0):
        splits = []
        for label in labels:
            trial = small_trial(label)
            trial.split = None
            counts: dict = {}
            append_trial(folder, trial, RATE, ["LO", "RO"], split_seed=seed, split_table=counts)
            splits.append(trial.split)
        return splits, counts

    labels = [("R", "LO")] * 10 + [("D", "RO")] * 5
    splits, counts = record(tmp_path / "a", labels)
    assert set(splits) == {"train", "validation", "test"}
    ts = read_trials(tmp_path / "a")
    assert [t.split for t in ts.trials] == splits  # written to the manifest
    by_class = {lab: [t.split for t in ts.trials if t.label == lab] for lab in set(labels)}
    assert [by_class[("R", "LO")].count(k) for k in ("train", "validation", "test")] == [6, 2, 2]
    assert [by_class[("D", "RO")].count(k) for k in ("train", "validation", "test")] == [3, 1, 1]
    assert counts == {"train": 3, "validation": 1, "test": 1}  # the last class' counts after its last trial
    assert record(tmp_path / "b", labels)[0] == splits  # reproducible
    # a trial that comes with a split keeps it; fractions are honoured
    fixed = small_trial()
    append_trial(tmp_path / "a", fixed, RATE, ["LO", "RO"])
    assert fixed.split == "train"
    only_test = small_trial()
    only_test.split = None
    append_trial(tmp_path / "c", only_test, RATE, ["LO", "RO"], split_fractions=(0.0, 0.0, 1.0))
    assert only_test.split == "test"
    with pytest.raises(RecordingError, match="fractions"):
        bad = small_trial()
        bad.split = None
        append_trial(tmp_path / "d", bad, RATE, ["LO", "RO"], split_fractions=(0.5, 0.5, 0.5))


def test_append_trial_refuses_mismatched_folders(tmp_path):
    existing = tmp_path / "set"
    write_trials(
        existing,
        TrialSet(
            trials=[small_trial(objects=("A", "B"), label=("R", "A"))],
            objects=["A", "B"],
            behaviours=["R"],
            rate_hz=RATE,
        ),
    )
    with pytest.raises(RecordingError, match="has objects"):
        append_trial(existing, small_trial(), RATE, ["LO", "RO"])
    with pytest.raises(RecordingError, match="sampled at"):
        append_trial(existing, small_trial(objects=("A", "B"), label=("R", "A")), 100.0, ["A", "B"])
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("hello")
    with pytest.raises(RecordingError, match="not a trial folder"):
        append_trial(other, small_trial(), RATE, ["LO", "RO"])
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "manifest.json").write_text("{")
    with pytest.raises(RecordingError, match="cannot append"):
        append_trial(broken, small_trial(), RATE, ["LO", "RO"])


def publish(url, msgs, speedup=10.0, channel="VZ4000_FRAMES", stop=None):
    import lcm

    lc = lcm.LCM(url)
    for m in msgs:
        if stop is not None and stop.is_set():
            return
        lc.publish(channel, m.encode())
        time.sleep(1.0 / (RATE * speedup))


def test_recorder_over_lcm_appends_trials_and_keeps_the_raw_log(tmp_path):
    from dmp_recognition.mocap.logtools import read_marker_log

    url = unique_lcm_url()
    folder = tmp_path / "rec"
    state = ConsoleState()
    done = []
    settings = RecorderSettings(lcm_url=url, wait_timeout=10.0)
    for k, (b, o) in enumerate([("R", "LO"), ("L", "LO")]):
        rec = DemonstrationRecorder(settings, folder, b, o, state=state, on_done=done.append).start()
        # frames before the recorder's rest: the first rest frames plus a reach
        end = np.asarray(DEFAULT_OBJECTS["LO"]) + ((-0.01, -0.07, 0.0) if b == "R" else (-0.01, 0.07, 0.0))
        pub = threading.Thread(target=publish, args=(url, reach_frames(end=end, t0=10.0 * k, seq0=1000 * k)))
        pub.start()
        assert rec.wait(10.0), "recording did not finish"
        pub.join()
        assert rec.outcome == "done", rec.error
        assert done[-1] is rec
    ts = read_trials(folder)
    assert [t.label for t in ts.trials] == [("R", "LO"), ("L", "LO")]
    assert [t.trial_id for t in ts.trials] == ["rec_R_LO_001", "rec_L_LO_001"]
    snap = state.snapshot().recording
    assert snap.phase == "done" and snap.trials == 2 and snap.last_trial == "rec_L_LO_001"
    assert sorted(p.name for p in (folder / "raw").glob("*.lcmlog")) == ["rec_L_LO_001.lcmlog", "rec_R_LO_001.lcmlog"]
    assert ts.trials[1].meta["source_log"] == "raw/rec_L_LO_001.lcmlog"
    log = read_marker_log(folder / "raw" / "rec_L_LO_001.lcmlog")
    assert log.names == ["wrist", "LO", "RO"] and len(log) == rec.result.frames
    assert any("recorded trial rec_L_LO_001" in e.text for e in state.entries_since(0))
    # the default split is assigned per class (first trial of a class: train) and printed in the log panel
    assert [t.split for t in ts.trials] == ["train", "train"]
    assert any(
        "trial rec_L_LO_001 split: train (assigned (stratified, seeded)); L on LO: train 1, validation 0, "
        "test 0" in e.text
        for e in state.entries_since(0)
    )


def test_recorder_without_frames_warns_and_gives_up(tmp_path):
    state = ConsoleState()
    settings = RecorderSettings(lcm_url=unique_lcm_url(), wait_timeout=0.6, no_frames_timeout=0.2)
    rec = DemonstrationRecorder(settings, tmp_path / "rec", "R", "LO", state=state).start()
    assert rec.wait(3.0)
    assert rec.outcome == "failed" and "no frame with the wrist marker 'wrist' within 0.6 s" in rec.error
    logs = [e.text for e in state.entries_since(0)]
    assert any("is the VZ4000 driver running?" in t for t in logs)
    assert state.snapshot().recording.phase == "failed"
    assert not (tmp_path / "rec").exists()


def test_recorder_cancel(tmp_path):
    state = ConsoleState()
    rec = DemonstrationRecorder(
        RecorderSettings(lcm_url=unique_lcm_url()), tmp_path / "rec", "R", "LO", state=state
    ).start()
    rec.cancel()
    assert rec.wait(2.0) and rec.outcome == "cancelled"
    assert state.snapshot().recording.phase == "cancelled"


def test_recorder_reports_an_lcm_url_that_cannot_open(tmp_path):
    with pytest.raises(RecordingError, match="LCM cannot open"):
        DemonstrationRecorder(RecorderSettings(lcm_url="udpm://999.1.1.1:1"), tmp_path, "R", "LO").start()


def test_time_base_without_device_time():
    """Frames without device time (ASCII framing without a time token) use the host receive time."""
    msgs = reach_frames()
    for m in msgs:
        m.device_time = math.nan
    cap = MotionCapture(RecorderSettings(), "R", "LO")
    assert feed(cap, msgs)[-1] == "complete"
    assert cap.result().trial.label == ("R", "LO")


def test_trial_folder_counts_duplicates_and_removal(tmp_path):
    from dmp_recognition.console.trial_folder import class_counts, find_duplicate, remove_trial

    folder = tmp_path / "trials"
    assert class_counts(folder) == {} and find_duplicate(folder, "x") is None
    first, _ = append_trial(folder, small_trial(), RATE, ["LO", "RO"], raw_log=True)
    (folder / "raw").mkdir(exist_ok=True)
    (folder / "raw" / f"{first}.lcmlog").write_bytes(b"log")
    other = small_trial()
    other.hand = other.hand + 0.01  # 1 cm away: another demonstration
    second, _ = append_trial(folder, other, RATE, ["LO", "RO"])
    same = small_trial()
    same.hand = same.hand + 5e-5  # within 0.1 mm of the first: the same recording
    third, _ = append_trial(folder, same, RATE, ["LO", "RO"])
    append_trial(folder, small_trial(("D", "RO")), RATE, ["LO", "RO"])
    assert class_counts(folder) == {("R", "LO"): 3, ("D", "RO"): 1}
    assert find_duplicate(folder, second) is None and find_duplicate(folder, third) == first
    assert remove_trial(folder, first) == 3
    assert not (folder / "raw" / f"{first}.lcmlog").exists()
    assert [t.trial_id for t in read_trials(folder).trials] == [second, third, "rec_D_RO_001"]
    assert find_duplicate(folder, third) is None
    with pytest.raises(Exception, match="no trial"):
        remove_trial(folder, first)
