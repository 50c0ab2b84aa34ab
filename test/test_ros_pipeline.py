"""The recognizer node's frame logic without ROS (dmp_recognition.ros.recognizer_pipeline): decisions equal the
offline EpisodeRunner's, bad input is counted and survived, services' effects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmp_recognition.recognition import RecognizerInputError
from dmp_recognition.recognition.episodes import DECIDED, IDLE, OBSERVING, EpisodeRunner, MotionSegmenter
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import UnknownModeError, make_recognizer
from dmp_recognition.ros.recognizer_pipeline import RecognizerPipeline
from dmp_recognition.testing import recognizer_testing as rt

MODEL = "test/data/model_reaching"
T0_US = 1_700_000_000_000_000
LO, RO = np.array([0.45, 0.17, 1.15]), np.array([0.45, -0.17, 1.15])


def pipeline(reaching_model, **sections) -> RecognizerPipeline:
    raw = {"model_path": MODEL}
    raw.update(sections)
    return RecognizerPipeline(load_params(raw), reaching_model, make_recognizer)


def encode(k: int, t: float, markers: dict, utime: int | None = None, device_time: float | None = None) -> bytes:
    us = T0_US + int(round(t * 1e6)) if utime is None else utime
    return rt.frame_message(k, us, t if device_time is None else device_time, markers).encode()


def run(pipe, frames) -> list:
    return [
        pipe.process(encode(k, f.device_time, f.markers), receive_time=T0_US * 1e-6 + f.device_time)
        for k, f in enumerate(frames)
    ]


@pytest.fixture(scope="module")
def stream(reaching_set):
    return rt.stream_frames(reaching_set.test[:8])


def decisions(outs) -> list:
    return [(o.episode, o.decision.t, o.decision.behaviour, o.decision.object) for o in outs if o.decision]


def test_decisions_equal_offline_episode_runner(reaching_model, stream):
    pipe = pipeline(reaching_model)
    outs = run(pipe, stream)
    got = decisions(outs)
    assert len(got) >= 6
    assert got == rt.offline_decisions([(f.device_time, f.markers) for f in stream], reaching_model, make_recognizer)
    c = pipe.counters
    assert c.processed == len(stream) and c.decisions == len(got) and c.undecodable == 0
    # one decision per episode, stamped with its frame's driver time
    assert len({g[0] for g in got}) == len(got)
    for o in outs:
        if o.decision is not None:
            assert o.decision_stamp_us == T0_US + int(round(o.decision.t * 1e6))


def test_episode_runner_without_stream_rules_sees_the_same_on_clean_single_trials(reaching_model, reaching_set):
    """On one trial with no occlusion gap the node is exactly EpisodeRunner (no rule of its own acts)."""
    tr = next(t for t in reaching_set.test if np.isfinite(t.hand).all())
    pipe = pipeline(reaching_model)
    runner = EpisodeRunner(
        make_recognizer("paper", reaching_model, threshold=1.9, rate_hz=30.0, rollout_horizon=1.0),
        MotionSegmenter(0.05, 3, 0.3),
        5.0,
    )
    for k in range(tr.t.shape[0]):
        objs = {o: tr.object_position(o, k) for o in tr.objects}
        out = pipe.process(encode(k, tr.t[k], {"wrist": tr.hand[k], **objs}))
        upd = runner.push(tr.t[k], tr.hand[k], objs)
        assert out.phase == upd.phase
        if upd.state is not None:
            np.testing.assert_array_equal(out.state.errors, upd.state.errors)
        assert (out.decision is None) == (upd.new_decision is None)


def test_rollout_horizon_does_not_change_results(reaching_model, stream):
    a = decisions(run(pipeline(reaching_model, rollout_horizon=0.3), stream))
    b = decisions(run(pipeline(reaching_model, rollout_horizon=3.0), stream))
    assert a == b and a


def test_track_loss_rule_removes_spurious_episodes(reaching_model, stream):
    with_rule = pipeline(reaching_model)
    without = pipeline(reaching_model, segmentation={"track_loss_reset": None})
    run(with_rule, stream)
    run(without, stream)
    # the wrist reappears at the next start pose after being hidden: without the rule the velocity fit spans
    # the jump and fakes an onset at rest (an episode that ends undecided)
    assert with_rule.counters.track_loss_resets == 7
    assert with_rule.counters.undecided == 0
    assert without.counters.undecided > 0
    assert without.counters.episodes > with_rule.counters.episodes


def test_undecodable_messages_are_counted_and_survived(reaching_model, stream):
    pipe = pipeline(reaching_model)
    good = run(pipeline(reaching_model), stream[:60])
    outs = []
    for k, f in enumerate(stream[:60]):
        outs.append(pipe.process(encode(k, f.device_time, f.markers)))
        bad = pipe.process(b"\x00garbage" * (k % 3))
        assert bad.frame is None and not bad.processed and bad.drop_reason == "undecodable"
    assert pipe.counters.undecodable == 60
    assert "undecodable" in pipe.last_error
    assert [o.phase for o in outs] == [o.phase for o in good]


def test_occluded_nan_missing_and_unknown_markers(reaching_model):
    pipe = pipeline(reaching_model)
    base = {"wrist": np.array([0.1, -0.25, 0.95]), "LO": LO, "RO": RO}
    pipe.process(encode(0, 0.0, base))
    pipe.process(encode(1, 1 / 30, {**base, "wrist": np.full(3, np.nan)}))  # occluded
    pipe.process(encode(2, 2 / 30, {k: v for k, v in base.items() if k != "wrist"}))  # wrist absent
    pipe.process(encode(3, 3 / 30, {**base, "extra": np.zeros(3)}))  # unknown marker
    msg = rt.frame_message(4, T0_US + 133_333, 4 / 30, base)
    msg.position[0] = [math.nan, 0.0, 0.0]  # visible but NaN
    out = pipe.process(msg.encode())
    c = pipe.counters
    assert (c.wrist_occluded, c.wrist_missing, c.nan_positions, c.unknown_marker_frames) == (1, 1, 1, 1)
    assert pipe.unknown_markers == ["extra"]
    assert out.processed and out.wrist is None and c.processed == 5


def test_objects_are_held_when_occluded_and_missing_objects_are_left_out(reaching_model, stream):
    # RO occluded after the first frame: its last position is held, episodes still see both objects
    pipe = pipeline(reaching_model)
    outs = []
    for k, f in enumerate(stream[:200]):
        m = dict(f.markers)
        if k > 0:
            m["RO"] = np.full(3, np.nan)
        outs.append(pipe.process(encode(k, f.device_time, m)))
    assert pipe.counters.object_occluded["RO"] == 199
    assert all(set(o.objects) == {"LO", "RO"} for o in outs)
    assert pipe.counters.onsets_missing_objects == 0
    # RO never seen: episodes start with LO only
    pipe = pipeline(reaching_model)
    outs = [
        pipe.process(encode(k, f.device_time, {n: p for n, p in f.markers.items() if n != "RO"}))
        for k, f in enumerate(stream[:200])
    ]
    assert pipe.counters.object_missing["RO"] == 200
    assert pipe.counters.onsets_missing_objects >= 1
    assert "without objects ['RO']" in pipe.last_error
    assert {lab[1] for o in outs if o.state is not None for lab in o.state.labels} == {"LO"}


def test_no_object_at_all_counts_episode_errors_and_keeps_running(reaching_model, stream):
    pipe = pipeline(reaching_model)
    outs = [pipe.process(encode(k, f.device_time, {"wrist": f.markers["wrist"]})) for k, f in enumerate(stream[:200])]
    assert pipe.counters.episode_errors >= 1
    assert "could not start" in pipe.last_error
    assert all(o.phase == IDLE for o in outs) and all(o.processed for o in outs)
    # the stream recovers once objects are seen
    later = [pipe.process(encode(1000 + k, 100 + f.device_time, f.markers)) for k, f in enumerate(stream)]
    assert any(o.decision is not None for o in later)


def test_out_of_order_duplicate_and_time_reset(reaching_model, stream):
    pipe = pipeline(reaching_model)
    m = stream[0].markers
    assert pipe.process(encode(0, 10.0, m)).processed
    dup = pipe.process(encode(1, 10.0, m))
    late = pipe.process(encode(2, 9.9, m))
    assert (dup.drop_reason, late.drop_reason) == ("duplicate", "out_of_order")
    assert pipe.process(encode(3, 10.1, m)).processed
    reset = pipe.process(encode(4, 2.0, m))  # more than time_reset_threshold (1 s) back: a restarted stream
    assert reset.processed and "time_reset" in reset.events
    c = pipe.counters
    assert (c.duplicates, c.out_of_order, c.time_resets, c.processed) == (1, 1, 1, 3)
    assert pipe.process(encode(5, 2.1, m)).processed


def test_sequence_gaps_and_restarts(reaching_model, stream):
    pipe = pipeline(reaching_model)
    m = stream[0].markers
    for k, seq in enumerate([0, 1, 2, 5, 6, 0, 1]):
        pipe.process(rt.frame_message(seq, T0_US + k * 33_333, k / 30, m).encode())
    assert (pipe.counters.sequence_gaps, pipe.counters.sequence_restarts) == (2, 1)


def test_time_sources(reaching_model, stream):
    m = stream[0].markers
    dev = pipeline(reaching_model, input={"time_source": "device"})
    out = dev.process(encode(0, 0.0, m, device_time=math.nan))
    assert out.drop_reason == "invalid_time" and dev.counters.invalid_time == 1
    auto = pipeline(reaching_model)
    assert auto.process(encode(0, 0.0, m, utime=T0_US + 5_000_000, device_time=math.nan)).t == pytest.approx(
        (T0_US + 5_000_000) * 1e-6
    )
    out = auto.process(encode(1, 0.0, m, device_time=3.25))  # device time appears: far back -> time reset
    assert out.t == 3.25 and out.processed and auto.counters.time_resets == 1
    host = pipeline(reaching_model, input={"time_source": "host"})
    assert host.process(encode(0, 0.0, m, utime=T0_US, device_time=7.0)).t == pytest.approx(T0_US * 1e-6)


def test_stamp_sources(reaching_model, stream):
    m = stream[0].markers
    host = pipeline(reaching_model)
    assert host.process(encode(0, 0.0, m, utime=T0_US + 42), receive_time=5.0).stamp_us == T0_US + 42
    recv = pipeline(reaching_model, output={"stamp_source": "receive"})
    assert recv.process(encode(0, 0.0, m, utime=T0_US + 42), receive_time=5.0).stamp_us == 5_000_000


def test_episode_without_decision_is_flagged_once(reaching_model, stream):
    pipe = pipeline(reaching_model, upsilon=float("inf"))
    outs = run(pipe, stream)
    phases = [o.phase for o in outs]
    assert DECIDED not in phases and OBSERVING in phases
    ended = [o for o in outs if o.ended_undecided]
    assert len(ended) == pipe.counters.episodes == pipe.counters.undecided == 8
    assert all(o.phase == IDLE and o.final_state is not None and o.final_state.decision is None for o in ended)
    assert all(o.final_state.frames > 10 for o in ended)
    decided = pipeline(reaching_model)
    assert not any(o.ended_undecided for o in run(decided, stream)) and decided.counters.undecided == 0


def test_set_threshold_applies_when_idle_or_at_episode_end(reaching_model, stream):
    pipe = pipeline(reaching_model)
    with pytest.raises(RecognizerInputError, match=">= 1"):
        pipe.set_threshold(0.9)
    assert pipe.set_threshold(2.5) is True
    assert pipe.runner.recognizer.threshold == 2.5
    k = 0
    while pipe.phase == IDLE:
        f = stream[k]
        pipe.process(encode(k, f.device_time, f.markers))
        k += 1
    assert pipe.set_threshold(1.5) is False and pipe.pending_change
    assert pipe.runner.recognizer.threshold == 2.5  # the running episode keeps its threshold
    while pipe.phase != IDLE:
        f = stream[k]
        pipe.process(encode(k, f.device_time, f.markers))
        k += 1
    assert not pipe.pending_change and pipe.runner.recognizer.threshold == 1.5 and pipe.threshold == 1.5


def test_set_library_checks_dimension(reaching_model, tmp_path):
    pipe = pipeline(reaching_model)

    class Flat:
        dim_ = 2

    with pytest.raises(RecognizerInputError, match="2-D"):
        pipe.set_library(Flat(), "flat")
    assert pipe.set_library(reaching_model, str(tmp_path)) is True
    assert pipe.model_path == str(tmp_path)


def test_reset_ends_the_episode(reaching_model, stream):
    pipe = pipeline(reaching_model)
    k = 0
    while pipe.phase == IDLE:
        f = stream[k]
        pipe.process(encode(k, f.device_time, f.markers))
        k += 1
    ep = pipe.runner.episode
    assert pipe.reset() == f"episode {ep} ended by reset (observing)"
    assert pipe.phase == IDLE and pipe.counters.resets == 1
    assert pipe.reset().startswith("idle")


def test_simulated_paths_and_snapshot(reaching_model, stream):
    pipe = pipeline(reaching_model)
    assert pipe.simulated_paths(0.5) is None
    k = 0
    while pipe.phase != OBSERVING:
        f = stream[k]
        pipe.process(encode(k, f.device_time, f.markers))
        k += 1
    labels, xs = pipe.simulated_paths(0.5)
    assert len(labels) == 6 and xs.shape[1:] == (6, 3) and xs.shape[0] >= 2
    snap = pipe.snapshot()
    assert snap["phase"] == OBSERVING and snap["mode"] == "paper" and snap["behaviours"] == ["R", "D", "L"]


def test_make_recognizer_modes(reaching_model):
    rec = make_recognizer("paper", reaching_model, threshold=2.0, rate_hz=60.0, rollout_horizon=0.5)
    assert rec.threshold == 2.0 and rec.rollout_policy.dt == pytest.approx(1 / 60)
    with pytest.raises(UnknownModeError, match=r"'fancy' is not a recognizer mode; available: paper"):
        make_recognizer("fancy", reaching_model)
