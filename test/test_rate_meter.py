"""RateMeter driven by explicit timestamps (``now``), as the console's panels use it."""

import pytest

from dmp_recognition.rate_meter import RateMeter


class Clock:
    def __init__(self):
        self.t = 50.0

    def __call__(self):
        return self.t


def test_explicit_timestamps_match_the_clock_driven_meter():
    clock = Clock()
    driven, explicit = RateMeter(2.0, clock=clock), RateMeter(2.0, clock=clock)
    for _ in range(90):  # 30 Hz for 3 s
        clock.t += 1 / 30
        driven.tick()
        explicit.tick(now=clock.t)
    later = clock.t + 0.5  # measured at a time given, not the clock's (which stays put)
    assert explicit.rate(now=clock.t) == pytest.approx(driven.rate()) == pytest.approx(30.0, rel=0.02)
    assert explicit.rate(now=later) == pytest.approx(22.5, rel=0.03)  # the last 1.5 s of events
    assert explicit.seconds_since_last(now=later) == pytest.approx(0.5)
    assert explicit.seconds_since_last() == pytest.approx(0.0)


def test_reset_at_a_given_time_measures_over_the_new_stream_only():
    clock = Clock()
    m = RateMeter(2.0, clock=clock)
    start = clock.t + 10.0  # the stream starts 10 s after the meter (the clock is not advanced)
    m.reset(now=start)
    for k in range(1, 16):  # 0.5 s at 30 Hz
        m.tick(now=start + k / 30)
    assert m.rate(now=start + 0.5) == pytest.approx(30.0, rel=0.02)
    assert m.count == 15
