"""ROS messages of the recognizer node (dmp_recognition.ros.recognizer_messages), without a ROS master."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from dmp_recognition.msg import Decision, MarkerFrame, RecognitionSignals

from dmp_recognition.recognition.episodes import IDLE
from dmp_recognition.ros import recognizer_messages as rm
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.ros.recognizer_pipeline import RecognizerPipeline
from dmp_recognition.testing import recognizer_testing as rt

T0_US = 1_700_000_000_123_456


@pytest.fixture(scope="module")
def outputs(reaching_model, reaching_set):
    params = load_params({"model_path": "test/data/model_reaching"})
    pipe = RecognizerPipeline(params, reaching_model, make_recognizer)
    outs, viz = [], None
    for k, f in enumerate(rt.stream_frames(reaching_set.test[:2])):
        out = pipe.process(rt.frame_message(k, T0_US + int(f.device_time * 1e6), f.device_time, f.markers).encode())
        outs.append(out)
        if out.decision is not None and viz is None:
            viz = rm.visualization_msg(out, params, pipe.observed(), pipe.simulated_paths(0.5))
    return params, outs, viz


def roundtrip(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    out = type(msg)()
    out.deserialize(buf.getvalue())
    return out


def test_stamp_is_exact():
    t = rm.stamp(T0_US)
    assert t.secs == T0_US // 1_000_000 and t.nsecs == (T0_US % 1_000_000) * 1000
    assert t.to_nsec() // 1000 == T0_US


def test_signals_messages(outputs):
    _, outs, _ = outputs
    idle = next(o for o in outs if o.phase == IDLE)
    m = roundtrip(rm.signals_msg(idle, "paper"))
    assert m.state == RecognitionSignals.IDLE and list(m.signals) == [] and m.elapsed == 0.0
    obs = next(o for o in outs if o.phase == "observing" and o.state.frames > 3)
    m = roundtrip(rm.signals_msg(obs, "paper"))
    assert m.state == RecognitionSignals.OBSERVING and m.mode == "paper" and m.header.frame_id == "world"
    assert list(zip(m.behaviours, m.objects)) == [tuple(lab) for lab in obs.state.labels]
    assert sum(m.signals) == pytest.approx(1.0)
    np.testing.assert_allclose(m.cumulative_errors, obs.state.errors)
    assert m.frames == obs.state.frames and m.elapsed == pytest.approx(obs.state.elapsed)
    assert m.header.stamp.to_nsec() // 1000 == obs.stamp_us
    dec = next(o for o in outs if o.decision is not None)
    assert rm.signals_msg(dec, "paper").state == RecognitionSignals.DECIDED
    assert RecognitionSignals.REJECTED not in rm.PHASE_CODES.values(), "left to modes with a reject option"


def test_decision_message(outputs):
    _, outs, _ = outputs
    out = next(o for o in outs if o.decision is not None)
    d = out.decision
    m = roundtrip(rm.decision_msg(out, "paper"))
    assert isinstance(m, Decision)
    assert (m.behaviour, m.object, m.episode, m.mode) == (d.behaviour, d.object, out.episode, "paper")
    assert m.ratio == pytest.approx(d.ratio) and m.ratio > m.threshold == pytest.approx(1.9)
    assert m.latency == pytest.approx(d.elapsed) and m.frames == d.frame + 1
    assert [m.object_position.x, m.object_position.y, m.object_position.z] == pytest.approx(list(d.object_position))
    assert m.header.stamp.to_nsec() // 1000 == out.decision_stamp_us


def test_marker_frame_message_keeps_occlusion(outputs):
    _, outs, _ = outputs
    out = next(o for o in outs if o.wrist is None)
    m = roundtrip(rm.marker_frame_msg(out))
    assert isinstance(m, MarkerFrame)
    assert list(m.names) == ["wrist", "LO", "RO"] and list(m.tcm_ids) == [1, 1, 1] and list(m.led_ids) == [1, 2, 3]
    assert list(m.visible) == [False, True, True]
    assert math.isnan(m.positions[0].x) and m.positions[1].y == pytest.approx(out.frame.position[1][1])
    assert m.sequence == out.frame.sequence and m.device_time == pytest.approx(out.frame.device_time)


def test_transforms(outputs):
    params, outs, _ = outputs
    vis = next(o for o in outs if o.wrist is not None)
    tfs = rm.transforms(vis, params)
    assert [t.child_frame_id for t in tfs] == ["wrist", "object_LO", "object_RO"]
    assert all(t.header.frame_id == "world" and t.transform.rotation.w == 1.0 for t in tfs)
    assert tfs[0].transform.translation.x == pytest.approx(vis.wrist[0])
    hidden = next(o for o in outs if o.wrist is None)
    assert [t.child_frame_id for t in rm.transforms(hidden, params)] == ["object_LO", "object_RO"]


def test_visualization_markers(outputs):
    _, outs, viz = outputs
    assert viz is not None
    ns = [mk.ns for mk in viz.markers]
    assert viz.markers[0].action == viz.markers[0].DELETEALL
    assert ns.count("hypotheses") == 6 and ns.count("objects") == 2 and ns.count("observed") == 1
    hyp = [mk for mk in viz.markers if mk.ns == "hypotheses"]
    widest = max(hyp, key=lambda mk: mk.scale.x)
    reddest = max(hyp, key=lambda mk: mk.color.r)
    assert widest.id == reddest.id, "the decided hypothesis has the highest signal and is drawn thicker"
    assert all(len(mk.points) >= 2 for mk in hyp)
    dec = next(o for o in outs if o.decision is not None).decision
    green = [mk for mk in viz.markers if mk.ns == "objects" and mk.color.g > 0.8]
    assert len(green) == 1 and green[0].pose.position.y == pytest.approx(dec.object_position[1])


def test_signal_colour_runs_from_blue_to_red():
    lo, hi = rm.signal_colour(0.0), rm.signal_colour(1.0)
    assert lo[2] > lo[0] and hi[0] > hi[2] and hi[3] > lo[3]
    assert rm.signal_colour(2.0) == hi and rm.signal_colour(-1.0) == lo


def test_rest_check_rejection_is_published_on_the_frame_that_ends_the_episode(reaching_model, reaching_set, tmp_path):
    """Rest points moved 0.5 m away: every episode must end rejected, its decision retracted; the real ones pass."""
    from dmp_recognition.recognition.rest_check import RestCheck

    real = RestCheck.fit(reaching_set.train, behaviours=reaching_model.behaviours_)
    real.calibrate(reaching_set.train[:60])
    moved = RestCheck(behaviours=real.behaviours, rest=real.rest + np.array([0.0, 0.0, 0.5]), threshold=real.threshold)
    frames = rt.stream_frames(reaching_set.test[:3])
    for check, expect in ((moved, True), (real, False)):
        path = check.save(tmp_path / f"rest_{expect}.json")
        params = load_params(
            {
                "model_path": "test/data/model_reaching",
                "mode": "reanchored",
                "upsilon": 1.023,
                "mode_params": {"horizon": 3, "rest_check": str(path)},
            }
        )
        pipe = RecognizerPipeline(params, reaching_model, make_recognizer)
        outs = [
            pipe.process(rt.frame_message(k, T0_US + int(f.device_time * 1e6), f.device_time, f.markers).encode())
            for k, f in enumerate(frames)
        ]
        ended = [o for o in outs if o.final_state is not None]
        assert len(ended) == pipe.counters.episodes == 3
        assert pipe.counters.decisions == 3
        assert all(o.ended_rejected == expect for o in ended)
        assert pipe.counters.ended_rejected == (3 if expect else 0)
        msgs = [roundtrip(rm.signals_msg(o, "reanchored")) for o in ended]
        assert {m.state for m in msgs} == ({RecognitionSignals.REJECTED} if expect else {RecognitionSignals.IDLE})
        for m, o in zip(msgs, ended):
            if expect:  # the rejected episode's last hypotheses go with it
                assert len(m.signals) == 6 and sum(m.signals) == pytest.approx(1.0) and m.episode == o.episode
                np.testing.assert_allclose(m.cumulative_errors, o.final_state.errors)
            else:
                assert len(m.signals) == 0
        if expect:
            assert "ended rejected" in pipe.last_error and all(o.final_state.reject_reason == "rest" for o in ended)


def test_implausible_driver_times_never_make_a_message_unserialisable(reaching_model, reaching_set):
    params = load_params({"model_path": "test/data/model_reaching"})
    pipe = RecognizerPipeline(params, reaching_model, make_recognizer)
    f = rt.stream_frames(reaching_set.test[:1])[0]
    for k, utime in enumerate([2**63 - 1, -(2**63), 2**32 * 1_000_000, 1]):
        out = pipe.process(rt.frame_message(k, utime, k / 30.0, f.markers).encode(), receive_time=1.7e9 + k)
        for msg in (rm.signals_msg(out, "paper"), rm.marker_frame_msg(out)):
            back = roundtrip(msg)
            assert 0 <= back.header.stamp.secs < 2**32
        if utime != 1:
            assert out.stamp_us == int((1.7e9 + k) * 1e6)  # the receive time, not the impossible capture time
    assert rm.stamp(-5).to_nsec() == 0 and rm.stamp(2**80).secs == 2**32 - 1


def test_marker_ids_the_message_cannot_hold_are_sent_as_zero(reaching_model, reaching_set):
    params = load_params({"model_path": "test/data/model_reaching"})
    pipe = RecognizerPipeline(params, reaching_model, make_recognizer)
    f = rt.stream_frames(reaching_set.test[:1])[0]
    msg = rt.frame_message(0, T0_US, 0.0, f.markers)
    msg.tcm_id = [70_000, -1, 1]
    msg.led_id = [2, 2**31 - 1, 3]
    back = roundtrip(rm.marker_frame_msg(pipe.process(msg.encode())))
    assert list(back.tcm_ids) == [0, 0, 1] and list(back.led_ids) == [2, 0, 3]
