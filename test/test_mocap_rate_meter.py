"""The package's one rate meter (dmp_recognition.rate_meter), driven by an injected clock."""

import pytest

from dmp_recognition.rate_meter import RateMeter


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_rate_over_the_window_and_seconds_since_last():
    c = Clock()
    m = RateMeter(window_s=2.0, clock=c)
    assert m.rate() == 0.0 and m.seconds_since_last() is None and m.count == 0
    for _ in range(40):  # 20 Hz for 4 s
        c.t += 0.05
        m.tick()
    assert m.rate() == pytest.approx(20.0, rel=0.03) and m.count == 40
    c.t += 0.5
    assert m.seconds_since_last() == pytest.approx(0.5)
    assert m.rate() == pytest.approx(15.0, rel=0.05)  # the last 1.5 s of events in a 2 s window
    c.t += 5
    assert m.rate() == 0.0 and m.count == 40


def test_young_meter_and_batches():
    c = Clock()
    m = RateMeter(window_s=10.0, clock=c)
    c.t += 0.5
    m.tick(50)
    assert m.rate() == pytest.approx(100.0)  # over its age (0.5 s), not the 10 s window
    m.tick(0)
    assert m.count == 50
    m.reset()
    assert m.count == 0 and m.seconds_since_last() is None


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf")])
def test_bad_window(bad):
    with pytest.raises(ValueError):
        RateMeter(window_s=bad)
