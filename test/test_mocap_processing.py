"""Processing stage: units, calibration, names, repeats, half-updated frames, jump gate, time unwrap, drops."""

import math

import numpy as np
import pytest

from dmp_recognition.mocap.config import load_config
from dmp_recognition.mocap.framing import AsciiLineFraming, AstrobeeFraming, RawFrame
from dmp_recognition.mocap.processing import (
    STATUS_JUMP_REJECTED,
    STATUS_MISSING,
    STATUS_OCCLUDED,
    STATUS_VISIBLE,
    DeviceClock,
    FrameProcessor,
)

IDS = [(1, 1), (1, 2), (1, 3)]


def raw(t, xyz, ids=IDS):
    xyz = np.asarray(xyz, dtype=float)
    tcm, led = np.array(ids, dtype=np.int32).T
    return RawFrame(device_time=t, tcm_id=tcm.copy(), led_id=led.copy(), xyz_mm=xyz, visible=~(xyz == 0).any(axis=1))


@pytest.fixture
def cfg():
    return load_config(overrides={"framing": {"kind": "astrobee"}, "expected_rate_hz": 30.0})


def jitter(k, base, sd=0.2):
    return np.asarray(base, dtype=float) + np.random.default_rng(k).normal(0, sd, np.shape(base))


BASE = np.array([[250.0, -350.0, 1500.0], [-170.0, -150.0, 1150.0], [170.0, -150.0, 1150.0]])


def test_units_calibration_names_and_order(cfg):
    p = FrameProcessor(cfg)
    # device frame lists the markers in another order plus an unconfigured one
    f = p.process(raw(0.0, [BASE[2], [1.0, 2.0, 3.0], BASE[0]], ids=[(1, 3), (5, 5), (1, 1)]), 100.0)
    assert f.names == ["wrist", "LO", "RO"] and f.sequence == 0 and f.utime == 100_000_000
    assert f.status.tolist() == [STATUS_VISIBLE, STATUS_MISSING, STATUS_VISIBLE]
    np.testing.assert_allclose(f.position_of("wrist"), [0.10, -0.25, 0.95], atol=1e-12)
    np.testing.assert_allclose(f.position_of("RO"), [0.45, -0.17, 1.15], atol=1e-12)
    assert np.isnan(f.position_of("LO")).all() and not f.visible[1]
    cfg.publish_unconfigured = True
    f = FrameProcessor(cfg).process(raw(0.0, [BASE[2], [1.0, 2.0, 3.0], BASE[0]], ids=[(1, 3), (5, 5), (1, 1)]), 0)
    assert f.names == ["wrist", "LO", "RO", ""] and (f.tcm_id[3], f.led_id[3]) == (5, 5)


def test_zero_coordinates_are_not_visible(cfg):
    p = FrameProcessor(cfg)
    xyz = BASE.copy()
    xyz[1] = [0.0, -150.0, 1150.0]  # one coordinate 0 is enough
    f = p.process(raw(0.0, xyz), 0.0)
    assert f.status.tolist() == [STATUS_VISIBLE, STATUS_OCCLUDED, STATUS_VISIBLE]
    assert np.isnan(f.position[1]).all()
    cfg.hygiene.zero_is_invisible = False
    f = FrameProcessor(cfg).process(raw(0.0, xyz), 0.0)
    assert f.visible.all()


def test_repeats_are_not_republished(cfg):
    p = FrameProcessor(cfg)
    a = raw(1.0, jitter(1, BASE))
    assert p.process(a, 0.0) is not None
    assert p.process(raw(1.01, a.xyz_mm.copy()), 0.01) is None  # relay re-poll: new relay time, same data
    assert p.stats.repeated == 1
    f = p.process(raw(1.033, jitter(2, BASE)), 0.03)
    assert f.sequence == 1 and p.stats.published == 2


def test_repeat_uses_tracker_time_when_the_framing_carries_it():
    cfg = load_config(overrides={"transport": {"kind": "tcp"}, "framing": {"kind": "ascii"}})
    assert cfg.framing.carries_tracker_time
    p = FrameProcessor(cfg)
    occluded = np.zeros((3, 3))
    assert p.process(raw(1.0, occluded), 0.0) is not None
    assert p.process(raw(1.0, occluded), 0.0) is None  # same tracker time: a re-poll
    f = p.process(raw(1.0333, occluded), 0.0)  # new tracker frame, every marker still occluded
    assert f is not None and not f.visible.any()
    assert p.stats.repeated == 1


def test_half_updated_frame_is_dropped_and_completion_published(cfg):
    p = FrameProcessor(cfg)
    frames = [jitter(k, BASE) for k in range(6)]
    for k in range(3):
        assert p.process(raw(k / 30, frames[k]), k / 30) is not None
    half = frames[3].copy()
    half[1:] = frames[2][1:]  # LO and RO still old
    assert p.process(raw(3 / 30, half), 0.1) is None
    assert p.stats.half_updated == 1
    f = p.process(raw(3 / 30, frames[3]), 0.11)
    assert f is not None
    np.testing.assert_allclose(f.position, p.config.calibration.to_world(frames[3] * 1e-3), atol=1e-12)
    assert p.process(raw(4 / 30, frames[4]), 0.13) is not None
    assert p.stats.half_updated == 1 and p.stats.dropped == 0


def test_frozen_and_static_markers_do_not_block(cfg):
    p = FrameProcessor(cfg)
    frames = [jitter(k, BASE) for k in range(10)]
    published = 0
    for k in range(10):
        xyz = frames[k].copy()
        if k >= 3:
            xyz[2] = frames[2][2]  # RO stops updating at frame 3 (frozen value)
        published += p.process(raw(k / 30, xyz), k / 30) is not None
    assert published == 9 and p.stats.half_updated == 1  # one frame lost, then RO counts as frozen
    # a marker that moves once then holds perfectly still (noise-free objects) is never stale
    p = FrameProcessor(cfg)
    for k in range(10):
        xyz = frames[k].copy()
        xyz[1:] = BASE[1:] + (1.0 if k >= 4 else 0.0)
        assert p.process(raw(k / 30, xyz), k / 30) is not None
    assert p.stats.half_updated == 0


def test_jump_gate_rejects_reflections_then_reacquires(cfg):
    cfg.hygiene.max_consecutive_rejects = 3
    p = FrameProcessor(cfg)
    t = 0.0
    for k in range(3):
        p.process(raw(t, jitter(k, BASE)), t)
        t += 1 / 30
    jump = jitter(9, BASE)
    jump[0] += [400.0, 0.0, 0.0]  # 0.4 m in one frame: 12 m/s
    f = p.process(raw(t, jump), t)
    assert f.status[0] == STATUS_JUMP_REJECTED and not f.visible[0] and np.isnan(f.position[0]).all()
    assert f.visible[1:].all()
    t += 1 / 30
    f = p.process(raw(t, jitter(10, BASE)), t)  # back where it was: accepted
    assert f.status[0] == STATUS_VISIBLE
    statuses = []
    for k in range(5):  # the marker really moved 1 m: rejected 3 times, then accepted
        t += 1 / 30
        moved = jitter(20 + k, BASE)
        moved[0] += [1000.0, 0.0, 0.0]
        statuses.append(int(p.process(raw(t, moved), t).status[0]))
    assert statuses == [STATUS_JUMP_REJECTED] * 3 + [STATUS_VISIBLE] * 2
    assert p.stats.jump_rejections == 4


def test_jump_gate_allows_more_after_occlusion(cfg):
    p = FrameProcessor(cfg)
    p.process(raw(0.0, jitter(0, BASE)), 0.0)
    moved = jitter(1, BASE)
    moved[0] += [500.0, 0.0, 0.0]  # 0.5 m after 0.3 s occlusion: 1.7 m/s, plausible
    f = p.process(raw(0.3, moved), 0.3)
    assert f.status[0] == STATUS_VISIBLE and p.stats.jump_rejections == 0


def test_device_time_wrap_and_drops(cfg):
    cfg.framing.time_wrap_period = 10.0
    p = FrameProcessor(cfg)
    times = [9.9, 9.9333, 9.9667, 0.0, 0.0333, 0.1333]  # wrap, then 2 frames missing
    out = [p.process(raw(t, jitter(k, BASE)), 0.0).device_time for k, t in enumerate(times)]
    np.testing.assert_allclose(out, [9.9, 9.9333, 9.9667, 10.0, 10.0333, 10.1333])
    assert p.stats.time_wraps == 1 and p.stats.dropped == 2


def test_device_clock():
    c = DeviceClock(scale_s=1e-3, wrap_period=1000)
    assert c.update(990) == pytest.approx(0.99)
    assert c.update(5) == pytest.approx(1.005) and c.wraps == 1
    assert c.update(995) == pytest.approx(0.995)  # late frame from before the wrap
    assert c.update(10) == pytest.approx(1.010) and c.wraps == 1
    assert math.isnan(c.update(math.nan))
    c = DeviceClock()
    c.update(5.0)
    c.update(1.0)
    assert c.resets == 1


def test_parsed_frames_flow_through(cfg):
    """Bytes -> framing -> processing for both framings give the same world positions."""
    world = np.array([[0.1, -0.25, 0.95], [0.45, 0.17, 1.15], [0.45, -0.17, 1.15]])
    mm = cfg.calibration.to_device(world) / cfg.scale_to_m
    a, s = AstrobeeFraming(), AsciiLineFraming()
    [ra] = a.feed_datagram(a.encode(5.0, [1, 1, 1], [1, 2, 3], mm))
    [rs] = s.feed(s.encode(5.0, [1, 1, 1], [1, 2, 3], mm))
    for r in (ra, rs):
        f = FrameProcessor(cfg).process(r, 0.0)
        np.testing.assert_allclose(f.position, world, atol=1e-6)


@pytest.mark.parametrize("bad", [1e308, -1e308, 1e300, 1e18, 1e4, -1e4, 5e11])
def test_implausible_device_time_is_dropped_counted_and_leaves_no_trace(cfg, bad):
    cfg.framing.time_wrap_period = 1000.0  # a bad frame must not fake a wrap-around either
    p = FrameProcessor(cfg)
    for k in range(3):
        assert p.process(raw(100 + k / 30, jitter(k, BASE)), k / 30) is not None
    assert p.process(raw(bad, jitter(3, BASE)), 3 / 30) is None
    f = p.process(raw(100 + 4 / 30, jitter(4, BASE)), 4 / 30)
    assert f is not None and f.device_time == pytest.approx(100 + 4 / 30)
    assert p.stats.time_rejections == 1 and p.stats.time_wraps == 0 and p.stats.time_resets == 0
    assert p.stats.dropped == 1  # the slot of the bad frame
    assert f.visible.all()  # the jump gate did not take the bad time


def test_device_time_may_jump_ahead_as_far_as_the_host_clock_did(cfg):
    p = FrameProcessor(cfg)
    assert p.process(raw(10.0, jitter(0, BASE)), 1000.0) is not None
    assert p.process(raw(70.0, jitter(1, BASE)), 1060.0) is not None  # a 60 s pause of the tracker
    assert p.stats.time_rejections == 0


def test_a_new_time_base_is_taken_after_confirm_frames(cfg):
    p = FrameProcessor(cfg)
    for k in range(3):
        p.process(raw(500 + k / 30, jitter(k, BASE)), k / 30)
    out = [p.process(raw(k / 30, jitter(10 + k, BASE)), 0.1 + k / 30) for k in range(4)]  # tracker restarted
    assert [f is None for f in out] == [True, True, False, False]
    assert p.stats.time_rejections == 2 and p.stats.time_resets == 1 and p.stats.dropped == 0
    assert out[2].device_time == pytest.approx(2 / 30)
