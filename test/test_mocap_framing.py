"""Framing layer on bytes alone: round trips, malformed input, bounded buffers, property tests."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmp_recognition.mocap.framing import (
    DEFAULT_MAX_ABS_MM,
    AsciiLineFraming,
    AstrobeeFraming,
    make_framing,
)

TCM = np.array([1, 1, 2])
LED = np.array([1, 2, 7])
XYZ = np.array([[250.125, -350.5, 1500.0], [-170.0, -150.25, 1150.75], [0.0, 0.0, 0.0]])


# -- Astrobee datagrams -------------------------------------------------------------------------------------------
def test_astrobee_round_trip_little_and_big_endian():
    for order in ("little", "big"):
        f = AstrobeeFraming(byte_order=order)
        data = f.encode(1_700_000_000.25, TCM, LED, XYZ)
        assert len(data) == 8 * (1 + 5 * 3)
        frame = f.parse(data)
        assert frame.device_time == 1_700_000_000.25
        assert frame.tcm_id.tolist() == [1, 1, 2] and frame.led_id.tolist() == [1, 2, 7]
        np.testing.assert_array_equal(frame.xyz_mm, XYZ)
        assert frame.visible.tolist() == [True, True, False]  # zeros: not visible


def test_astrobee_byte_order_matters():
    data = AstrobeeFraming("big").encode(1.0, TCM, LED, XYZ)
    assert AstrobeeFraming("little").feed_datagram(data) == []


@pytest.mark.parametrize("size", [0, 7, 9, 47, 49, 8 + 40 * 2 + 1])
def test_astrobee_wrong_size_counted_and_dropped(size):
    f = AstrobeeFraming()
    assert f.feed_datagram(bytes(size)) == []
    assert f.stats.errors == 1 and f.stats.bytes_discarded == size
    assert f.stats.error_kinds == {"wrong_size": 1}
    assert "8 + 40 n" in f.stats.last_error


def test_astrobee_rejects_nan_bad_ids_duplicates_and_too_many():
    f = AstrobeeFraming(max_markers=4)
    bad_xyz = XYZ.copy()
    bad_xyz[0, 1] = math.inf
    cases = {
        "non_finite": f.encode(1.0, TCM, LED, bad_xyz),
        "bad_id": f.encode(1.0, [1.5, 1, 2], LED, XYZ),
        "duplicate_marker": f.encode(1.0, [1, 1, 1], [1, 1, 3], XYZ),
        "too_many_markers": f.encode(1.0, [1] * 5, range(5), np.ones((5, 3))),
        "out_of_range": f.encode(1.0, TCM, LED, XYZ * 1e6),
    }
    for kind, data in cases.items():
        assert f.feed_datagram(data) == [], kind
    assert f.stats.error_kinds == {k: 1 for k in cases}
    assert f.stats.frames == 0
    with pytest.raises(Exception, match="datagram-only"):
        f.feed(b"x")


def test_astrobee_empty_frame_is_valid():
    frame = AstrobeeFraming().parse(np.float64(3.0).tobytes())
    assert frame.n_markers == 0 and frame.device_time == 3.0


# -- ASCII lines ------------------------------------------------------------------------------------------------
def test_ascii_round_trip_channel_and_pair_ids():
    f = AsciiLineFraming(channel_tcm=1)
    line = f.encode(12.5, TCM, LED, XYZ, id_style="pair")
    assert line == b"12.500000 1:1 250.125 -350.500 1500.000 1:2 -170.000 -150.250 1150.750 2:7 0.000 0.000 0.000\n"
    [frame] = f.feed(line)
    assert frame.device_time == 12.5 and frame.keys() == [(1, 1), (1, 2), (2, 7)]
    np.testing.assert_allclose(frame.xyz_mm, XYZ, atol=5e-4)
    assert frame.visible.tolist() == [True, True, False]
    with pytest.raises(ValueError, match="channel_tcm"):
        f.encode(0.0, TCM, LED, XYZ, id_style="channel")
    line = f.encode(1.0, [1, 1], [3, 4], XYZ[:2])
    assert line.startswith(b"1.000000 Channel3 ")
    [frame] = f.feed(line)
    assert frame.keys() == [(1, 3), (1, 4)]


@pytest.mark.parametrize("mode", ["time_leading", "time_trailing", "ignore_leading", "ignore_trailing"])
def test_ascii_extra_token_modes(mode):
    f = AsciiLineFraming(extra_token=mode)
    [frame] = f.feed(f.encode(4.25, TCM, LED, XYZ, id_style="pair"))
    if mode.startswith("time"):
        assert frame.device_time == 4.25
    else:
        assert math.isnan(frame.device_time)
    np.testing.assert_allclose(frame.xyz_mm, XYZ, atol=5e-4)


def test_ascii_ku_style_trailing_token_and_crlf():
    f = AsciiLineFraming(extra_token="ignore_trailing")
    [frame] = f.feed(b"Channel1 1.0 2.0 3.0 Channel2 4.0 5.0 6.0 17\r\n")
    assert frame.keys() == [(1, 1), (1, 2)]
    np.testing.assert_array_equal(frame.xyz_mm, [[1, 2, 3], [4, 5, 6]])


def test_ascii_stream_split_anywhere_gives_the_same_frames():
    f = AsciiLineFraming()
    stream = b"".join(f.encode(k / 30, TCM, LED, XYZ + k, id_style="pair") for k in range(20))
    whole = [fr.xyz_mm for fr in AsciiLineFraming().feed(stream)]
    rng = np.random.default_rng(1)
    g = AsciiLineFraming()
    got, i = [], 0
    while i < len(stream):
        n = int(rng.integers(1, 40))
        got += [fr.xyz_mm for fr in g.feed(stream[i : i + n])]
        i += n
    assert len(whole) == len(got) == 20
    for a, b in zip(whole, got):
        np.testing.assert_array_equal(a, b)
    assert g.stats.errors == 0 and g.buffered_bytes == 0


@pytest.mark.parametrize(
    "line,kind",
    [
        (b"1.0 Channel1 1 2", "token_count"),
        (b"1.0", "token_count"),
        (b"1.0 Channel1 1 2 x", "bad_number"),
        (b"nan Channel1 1 2 3", "bad_number"),
        (b"1.0 Channel1 1 inf 3", "non_finite"),
        (b"1.0 Channel1 1 2 1e300", "out_of_range"),
        (b"1.0 Marker7 1 2 3", "bad_id"),
        (b"1.0 Channel1 1 2 3 Channel1 4 5 6", "duplicate_marker"),
        (b"1.0 1:99999 1 2 3", "bad_id"),
        (b"1.0 \xff\xfe 1 2 3", "bad_id"),
    ],
)
def test_ascii_malformed_lines_are_counted_and_resynchronised(line, kind):
    f = AsciiLineFraming()
    good = f.encode(2.0, [1], [1], [[10.0, 20.0, 30.0]])
    frames = f.feed(good + line + b"\n" + good)
    assert len(frames) == 2
    assert f.stats.errors == 1
    if kind == "non_finite":
        assert set(f.stats.error_kinds) <= {"non_finite", "bad_number"}
    else:
        assert f.stats.error_kinds == {kind: 1}
    assert f.stats.bytes_discarded == len(line) + 1


def test_ascii_blank_lines_are_not_errors():
    f = AsciiLineFraming()
    assert f.feed(b"\n\r\n   \n") == [] and f.stats.errors == 0


def test_ascii_garbage_without_newline_does_not_grow_memory():
    f = AsciiLineFraming(max_line_bytes=1024)
    chunk = bytes(range(256)).replace(b"\n", b"") * 4
    for _ in range(2000):  # about 2 MB of garbage, never a newline
        assert f.feed(chunk) == []
        assert f.buffered_bytes <= 1024
    assert f.stats.errors == 1  # one overlong "line"
    assert f.stats.bytes_discarded > 1_900_000
    # the rest of the garbage line is dropped at the newline; the next line parses
    [frame] = f.feed(b"garbage tail\n" + f.encode(1.0, [1], [2], [[1.0, 2.0, 3.0]]))
    assert frame.keys() == [(1, 2)]


def test_ascii_datagram_lines():
    f = AsciiLineFraming()
    frames = f.feed_datagram(b"1.0 Channel1 1 2 3\n2.0 Channel1 4 5 6")
    assert [fr.device_time for fr in frames] == [1.0, 2.0]
    assert f.feed_datagram(b"1.0 Channel1 1 2") == [] and f.buffered_bytes == 0


def test_make_framing_by_name():
    assert isinstance(make_framing("ascii"), AsciiLineFraming)
    assert isinstance(make_framing("astrobee", byte_order="big"), AstrobeeFraming)
    with pytest.raises(ValueError):
        make_framing("vicon")


# -- properties -----------------------------------------------------------------------------------------------------
def _check_frames(frames):
    for fr in frames:
        assert np.isfinite(fr.xyz_mm).all()
        assert (np.abs(fr.xyz_mm) <= DEFAULT_MAX_ABS_MM).all()
        assert fr.xyz_mm.shape == (fr.n_markers, 3)
        assert len(set(fr.keys())) == fr.n_markers


SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(st.binary(max_size=2000))
def test_property_astrobee_any_bytes(data):
    f = AstrobeeFraming()
    frames = f.feed_datagram(data)
    _check_frames(frames)
    assert len(frames) + f.stats.errors == 1


@SETTINGS
@given(st.lists(st.binary(max_size=300), max_size=20))
def test_property_ascii_any_byte_chunks(chunks):
    f = AsciiLineFraming(max_line_bytes=256)
    for c in chunks:
        _check_frames(f.feed(c))
        assert f.buffered_bytes <= 256


_token = st.one_of(
    st.sampled_from(["Channel1", "Channel2", "1:3", "nan", "inf", "-0", "1e999", "12.5", "x", ""]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=6),
)


@SETTINGS
@given(st.lists(st.lists(_token, max_size=13).map(" ".join), max_size=8))
def test_property_ascii_token_soup(lines):
    f = AsciiLineFraming()
    data = "\n".join(lines).encode("utf-8", errors="replace") + b"\n"
    _check_frames(f.feed(data))


@SETTINGS
@given(
    st.lists(st.tuples(st.integers(0, 65535), st.integers(0, 65535)), min_size=1, max_size=30, unique=True),
    st.floats(-1e4, 1e4),
    st.integers(0, 2**32),
)
def test_property_round_trip(ids, t, seed):
    rng = np.random.default_rng(seed)
    xyz = np.round(rng.uniform(-5000, 5000, (len(ids), 3)), 3)
    tcm, led = np.array(ids).T
    a = AstrobeeFraming()
    fr = a.parse(a.encode(t, tcm, led, xyz))
    np.testing.assert_array_equal(fr.xyz_mm, xyz)
    assert fr.keys() == [tuple(i) for i in ids]
    s = AsciiLineFraming()
    [fr] = s.feed(s.encode(t, tcm, led, xyz, id_style="pair"))
    np.testing.assert_allclose(fr.xyz_mm, xyz, atol=1e-9)
    assert fr.keys() == [tuple(i) for i in ids]
    assert abs(fr.device_time - t) <= 5e-7
