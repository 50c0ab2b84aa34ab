"""Diagnostics of the recognizer node (dmp_recognition.ros.recognizer_diagnostics) from plain data."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_updater import DiagnosticStatusWrapper

from dmp_recognition.ros import recognizer_diagnostics as diag
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_pipeline import PipelineCounters
from dmp_recognition_lcm import driver_status_t

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def values(stat) -> dict:
    return {kv.key: kv.value for kv in stat.values}


@pytest.fixture
def setup():
    params = load_params({"model_path": "test/data/model_reaching"})
    clock = Clock()
    return params, clock, diag.Monitor(params, clock=clock)


def snapshot(**counters) -> dict:
    c = PipelineCounters(object_occluded={"LO": 0, "RO": 0}, object_missing={"LO": 0, "RO": 0})
    for k, v in counters.items():
        setattr(c, k, v)
    return {
        "counters": c,
        "phase": "idle",
        "episode": 3,
        "threshold": 1.9,
        "mode": "paper",
        "model_path": "m",
        "behaviours": ["R", "D", "L"],
        "pending_change": False,
        "unknown_markers": [],
        "last_error": "",
        "held_objects": ["LO", "RO"],
        "last_decision": None,
    }


def feed(monitor, clock, n, rate=30.0, visible=True, latency=0.001, processing=0.0005):
    for _ in range(n):
        clock.t += 1.0 / rate
        monitor.record(clock.t - processing, clock.t, visible, latency)


QUEUE = {"depth": 0, "high_water": 3, "overflows": 0, "receiver_alive": True, "receiver_error": None}


def test_input_ok_then_stale_then_no_frames(setup):
    params, clock, mon = setup
    feed(mon, clock, 200)
    st = diag.fill_input(DiagnosticStatusWrapper(), snapshot(messages=200, processed=200), mon, QUEUE, {})
    assert st.level == OK and "30.0 Hz" in st.message
    assert values(st)["Frames processed"] == "200"
    clock.t += 2.0
    st = diag.fill_input(DiagnosticStatusWrapper(), snapshot(), mon, QUEUE, {})
    assert st.level == ERROR and "stale" in st.message
    fresh = diag.Monitor(params, clock=clock)
    clock.t += 2.0
    st = diag.fill_input(DiagnosticStatusWrapper(), snapshot(), fresh, QUEUE, {})
    assert st.level == ERROR and "no marker frames on VZ4000_FRAMES" in st.message


def test_input_rate_drops_and_bad_frames_warn(setup):
    params, clock, mon = setup
    feed(mon, clock, 100, rate=20.0)
    st = diag.fill_input(DiagnosticStatusWrapper(), snapshot(), mon, QUEUE, {})
    assert st.level == WARN and "expected 30 Hz" in st.message
    feed(mon, clock, 200)
    st = diag.fill_input(
        DiagnosticStatusWrapper(),
        snapshot(),
        mon,
        dict(QUEUE, overflows=4),
        {"sequence_gaps": 3, "queue_overflows": 4, "undecodable": 2, "out_of_order": 1},
    )
    assert st.level == WARN and "7 frames dropped" in st.message and "2 undecodable" in st.message
    assert "1 out of order" in st.message and values(st)["Dropped here (queue overflow)"] == "4"
    st = diag.fill_input(
        DiagnosticStatusWrapper(), snapshot(), mon, dict(QUEUE, receiver_alive=False, receiver_error="boom"), {}
    )
    assert st.level == ERROR and "boom" in st.message


def test_latency(setup):
    params, clock, mon = setup
    feed(mon, clock, 100, latency=0.002, processing=0.001)
    st = diag.fill_latency(DiagnosticStatusWrapper(), mon, QUEUE, {})
    v = values(st)
    assert st.level == OK
    assert float(v["Processing latency median (ms)"]) == pytest.approx(1.0, abs=1e-6)
    assert float(v["Input latency p99 (ms)"]) == pytest.approx(2.0, abs=1e-6)
    feed(mon, clock, 100, latency=0.2, processing=0.02)
    st = diag.fill_latency(DiagnosticStatusWrapper(), mon, QUEUE, {"late": 100})
    assert st.level == WARN and "processing p99" in st.message and "100 late frames" in st.message
    assert mon.late == 100


def test_markers(setup):
    params, clock, mon = setup
    feed(mon, clock, 100, visible=False)
    st = diag.fill_markers(DiagnosticStatusWrapper(), snapshot(processed=100, wrist_missing=100), mon, {})
    assert st.level == ERROR and "'wrist' is in no frame" in st.message
    st = diag.fill_markers(DiagnosticStatusWrapper(), snapshot(processed=100, wrist_occluded=100), mon, {})
    assert st.level == WARN and "not visible in 100%" in st.message
    feed(mon, clock, 200, visible=True)
    snap = snapshot(processed=300)
    snap["held_objects"] = ["LO"]
    snap["unknown_markers"] = ["1:9"]
    st = diag.fill_markers(DiagnosticStatusWrapper(), snap, mon, {})
    assert st.level == WARN and "objects never seen: RO" in st.message and "unknown markers: 1:9" in st.message


def test_episodes(setup):
    st = diag.fill_episodes(DiagnosticStatusWrapper(), snapshot(decisions=2), {})
    assert st.level == OK and st.message == "idle, episode 3, 2 decisions"
    snap = snapshot(episode_errors=1)
    snap["last_error"] = "no object"
    st = diag.fill_episodes(DiagnosticStatusWrapper(), snap, {"episode_errors": 1})
    assert st.level == WARN and "no object" in st.message
    st = diag.fill_episodes(DiagnosticStatusWrapper(), snapshot(), {"internal_errors": 1})
    assert st.level == ERROR


def test_driver(setup):
    params, clock, mon = setup
    st = diag.fill_driver(DiagnosticStatusWrapper(), mon)
    assert st.level == OK and "no driver status" in st.message
    s = driver_status_t()
    s.source, s.connection_state, s.last_error = "udp://0.0.0.0:9090 astrobee", 2, ""
    mon.record_driver_status(s, clock.t)
    st = diag.fill_driver(DiagnosticStatusWrapper(), mon)
    assert st.level == OK and "connected" in st.message
    s.connection_state, s.last_error = 0, "connection refused"
    clock.t += 10.0
    st = diag.fill_driver(DiagnosticStatusWrapper(), mon)
    assert st.level == WARN and "disconnected: connection refused" in st.message and "s old" in st.message


def test_deltas_over_the_window(setup):
    params, clock, mon = setup
    first = mon.deltas(PipelineCounters(undecodable=5), {"late": 1})
    assert set(first) >= {"undecodable", "late"} and all(v == 0 for v in first.values())
    clock.t += 1.0
    d = mon.deltas(PipelineCounters(undecodable=8), {"late": 1})
    assert d["undecodable"] == 3
    clock.t += params.diagnostics.window + 1.0
    d = mon.deltas(PipelineCounters(undecodable=8), {"late": 1})
    assert d["undecodable"] == 0


def test_gates_and_time_jumps_are_reported(setup):
    params, clock, mon = setup
    feed(mon, clock, 150)
    snap = snapshot(
        processed=150,
        outside_workspace=4,
        implausible_speed=2,
        time_jumps=1,
        implausible_interval=7,
        episodes_ended_by_time_jump=1,
        decisions_refused=0,
    )
    deltas = {
        "outside_workspace": 4,
        "implausible_speed": 2,
        "time_jumps": 1,
        "implausible_interval": 7,
        "episodes_ended_by_time_jump": 1,
    }
    st = diag.fill_markers(DiagnosticStatusWrapper(), snap, mon, deltas)
    assert st.level == WARN and "4 wrist outside the workspace" in st.message and "2 wrist speed" in st.message
    assert values(st)["Ignored: wrist outside the workspace"] == "4"
    st = diag.fill_input(DiagnosticStatusWrapper(), snap, mon, QUEUE, deltas)
    assert st.level == WARN and "1 time jumps" in st.message and "7 implausible interval" in st.message
    st = diag.fill_episodes(DiagnosticStatusWrapper(), snap, deltas)
    assert st.level == WARN and "1 episodes ended by a jump forward in time" in st.message
    st = diag.fill_episodes(DiagnosticStatusWrapper(), snapshot(decisions_refused=1), {"decisions_refused": 1})
    assert st.level == ERROR and "refused" in st.message
    quiet = diag.fill_markers(DiagnosticStatusWrapper(), snapshot(processed=150, outside_workspace=4), mon, {})
    assert quiet.level == OK  # counted in the totals, no warning once the window has no new ones


def test_driver_diagnosis_is_shown_with_its_level(setup):
    params, clock, mon = setup
    s = driver_status_t()
    s.source, s.connection_state = "udp://0.0.0.0:9090 astrobee", 2
    s.level, s.diagnosis = driver_status_t.LEVEL_ERROR, "no frame parsed: the bytes look like ascii; check framing"
    s.parse_errors = 120
    mon.record_driver_status(s, clock.t)
    st = diag.fill_driver(DiagnosticStatusWrapper(), mon)
    assert st.level == ERROR and "check framing" in st.message
    assert {v.key: v.value for v in st.values}["Parse errors"] == "120"
    s.level, s.diagnosis = driver_status_t.LEVEL_WARN, "markers never seen: 1:3"
    st = diag.fill_driver(DiagnosticStatusWrapper(), mon)
    assert st.level == WARN and "1:3" in st.message
