"""A short version of bench/fault_mocap.py: the relay goes away 0.5 s of every 1.5 s over TCP, UDP and a pty;
the driver reconnects and counts every frame lost in between."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fault_mocap", ROOT / "bench" / "fault_mocap.py")
fault = importlib.util.module_from_spec(_spec)
sys.modules["fault_mocap"] = fault
_spec.loader.exec_module(fault)


@pytest.mark.parametrize("transport", fault.TRANSPORTS)
def test_relay_outages_are_survived_and_every_lost_frame_is_counted(transport):
    r = fault.run_case(transport, duration=3.2, period=1.5, down=0.5, rate=100.0)
    assert r["outages"] >= 2
    assert r["lost"] >= 40 * r["outages"]  # 0.5 s at 100 Hz per outage, at least most of it
    assert r["received"] > 100
    assert r["uncounted"] == 0, r
    assert r["parse_errors"] == 0 and r["internal_errors"] == 0
    if transport != "udp":  # a UDP listener stays bound: a silent relay is no disconnection
        assert r["reconnects"] >= r["outages"] - 1


def test_pty_name_taken_by_another_program_during_an_outage_the_driver_follows_the_link():
    # /dev/pts/N numbers are shared by every process: while the simulator's pty is gone another program takes its
    # name, so the simulator's next pty gets another one and the link moves; the driver must move with it
    r = fault.run_case("pty", duration=3.2, period=1.5, down=0.5, rate=100.0, intruder=True)
    assert r["takeovers"] >= 1, "no pty name was taken over: the scenario did not happen"
    assert r["outages"] >= 2
    assert r["reconnects"] >= r["outages"] - 1, r
    assert r["lost"] >= 40 * r["outages"]
    assert r["received"] > 100
    assert r["uncounted"] == 0, r
    assert r["parse_errors"] == 0 and r["internal_errors"] == 0
