"""Operator console: the pure state model and the panel renderers, fed with the real ROS message classes."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from dmp_recognition.msg import Decision, FaceState, MarkerFrame, ReactionEvent, RecognitionSignals
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from dmp_recognition.console import render
from dmp_recognition.console.state import ConsoleState

LABELS = [("R", "LO"), ("R", "RO"), ("L", "LO"), ("L", "RO")]


class Clock:
    """Manual monotonic clock (s)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make_state(**kw) -> tuple:
    clock = Clock()
    return ConsoleState(clock=clock, wall=lambda: 1.7e9 + clock.t, **kw), clock


def signals(episode, state, sig=None, elapsed=0.0, frames=0):
    m = RecognitionSignals(episode=episode, state=state, mode="paper", elapsed=elapsed, frames=frames)
    if sig is not None:
        m.behaviours = [b for b, _ in LABELS]
        m.objects = [o for _, o in LABELS]
        m.signals = list(sig)
        m.cumulative_errors = [0.1 * k for k in range(len(sig))]
    return m


def decision(episode, latency, behaviour="R", obj="LO", threshold=1.9):
    return Decision(
        episode=episode,
        behaviour=behaviour,
        object=obj,
        ratio=2.2,
        threshold=threshold,
        latency=latency,
        frames=12,
        mode="paper",
    )


def run_episode(st, clock, episode, n_frames, decide_at=None, rate=30.0, end_state=RecognitionSignals.IDLE):
    """Stream one episode: n_frames of signals, a decision at frame decide_at, then the end frame."""
    for k in range(n_frames):
        clock.t += 1 / rate
        s = min(0.25 + 0.02 * k, 0.9)
        rest = (1 - s) / 3
        decided = decide_at is not None and k >= decide_at
        if decide_at is not None and k == decide_at:
            st.on_decision(decision(episode, k / rate))
        st.on_signals(
            signals(
                episode,
                RecognitionSignals.DECIDED if decided else RecognitionSignals.OBSERVING,
                [s, rest, rest, rest],
                elapsed=k / rate,
                frames=k + 1,
            )
        )
    clock.t += 1 / rate
    st.on_signals(
        signals(
            episode,
            end_state,
            [0.25] * 4 if end_state == RecognitionSignals.REJECTED else None,
            elapsed=n_frames / rate,
        )
    )


def test_signals_update_bars_and_episode_state():
    st, clock = make_state()
    st.on_signals(signals(1, RecognitionSignals.OBSERVING, [0.4, 0.3, 0.2, 0.1], elapsed=0.1, frames=3))
    snap = st.snapshot()
    r = snap.recognition
    assert [(b.behaviour, b.object) for b in r.bars] == LABELS
    assert [b.signal for b in r.bars] == [0.4, 0.3, 0.2, 0.1]
    assert r.state == "OBSERVING" and r.episode == 1 and r.frames == 3 and r.bars_live
    st.on_signals(signals(1, RecognitionSignals.OBSERVING, [0.1, 0.2, 0.3, 0.4], elapsed=0.2, frames=6))
    assert [b.signal for b in st.snapshot().recognition.bars] == [0.1, 0.2, 0.3, 0.4]
    # an IDLE frame keeps the last bars, marked as not live
    st.on_signals(signals(1, RecognitionSignals.IDLE))
    r = st.snapshot().recognition
    assert r.state == "IDLE" and not r.bars_live and [b.signal for b in r.bars] == [0.1, 0.2, 0.3, 0.4]


def test_signal_rate_and_staleness():
    st, clock = make_state(rate_window=2.0, stale_after=1.0)
    for _ in range(31):
        clock.t += 1 / 30
        st.on_signals(signals(1, RecognitionSignals.OBSERVING, [0.25] * 4))
    r = st.snapshot().recognition
    assert r.rate_hz == pytest.approx(30.0, rel=0.02)
    assert not r.stale
    clock.t += 1.5
    r = st.snapshot().recognition
    assert r.stale and r.rate_hz == 0.0


def test_rates_of_a_stream_that_starts_late_or_resumes_are_not_diluted_by_the_silence():
    st, clock = make_state(rate_window=2.0, stale_after=1.0)
    for attempt in range(2):  # the stream starts 10 s after the console, then resumes after 5 s
        clock.t += 10.0 if attempt == 0 else 5.0
        for _ in range(15):  # 0.5 s at 30 Hz
            clock.t += 1 / 30
            st.on_signals(signals(1, RecognitionSignals.OBSERVING, [0.25] * 4))
        r = st.snapshot().recognition
        assert not r.stale and r.rate_hz == pytest.approx(30.0, rel=0.05)


def test_percent_of_motion_filled_when_episode_ends_at_rest():
    st, clock = make_state(rest_duration=0.3)
    run_episode(st, clock, 4, n_frames=45, decide_at=12)  # 1.5 s of signals, decision at 0.4 s
    d = st.snapshot().recognition.decision
    motion = 44 / 30 - 0.3
    assert d.status == "final" and d.end_reason == "rest"
    assert d.motion_duration == pytest.approx(motion)
    assert d.percent == pytest.approx(100 * 0.4 / motion)
    text = render.decision_text(d).plain
    assert f"{d.percent:.0f} % of the motion" in text and "0.400 s after onset" in text


def test_percent_pending_until_end_and_unknown_after_reset_or_max_duration():
    st, clock = make_state(rest_duration=0.3, max_episode_duration=1.0)
    st.on_decision(decision(1, 0.2))
    st.on_signals(signals(1, RecognitionSignals.DECIDED, [0.7, 0.1, 0.1, 0.1], elapsed=0.3))
    d = st.snapshot().recognition.decision
    assert d.status == "pending" and d.percent is None
    assert "when the episode ends" in render.decision_text(d).plain
    st.expect_episode_reset()
    st.on_signals(signals(1, RecognitionSignals.IDLE))
    d = st.snapshot().recognition.decision
    assert d.status == "unknown" and d.end_reason == "reset" and d.percent is None
    # an episode that reached the maximum duration has no known motion length
    run_episode(st, clock, 2, n_frames=31, decide_at=5)
    d = st.snapshot().recognition.decision
    assert d.episode == 2 and d.status == "unknown" and d.end_reason == "max duration"


def test_rejected_episode_logged_without_decision():
    st, clock = make_state()
    run_episode(st, clock, 3, n_frames=20, end_state=RecognitionSignals.REJECTED)
    snap = st.snapshot()
    assert snap.recognition.decision is None
    assert "no decision" in snap.recognition.last_episode
    assert any("episode 3 ended without a decision" in e.text for e in st.entries_since(0))


def test_rejection_after_a_decision_retracts_it():
    """The rest check rejects an episode on its last frame, after its decision: the console shows a retraction."""
    from dmp_recognition.console import render

    st, clock = make_state()
    run_episode(st, clock, 4, n_frames=30, decide_at=8, end_state=RecognitionSignals.REJECTED)
    d = st.snapshot().recognition.decision
    assert d.episode == 4 and d.status == "retracted" and d.end_reason == "no known action"
    assert "RETRACTED" in st.snapshot().recognition.last_episode
    assert any("decision R on LO is retracted" in e.text for e in st.entries_since(0))
    assert "RETRACTED" in render.decision_text(d).plain


def test_joining_an_episode_after_its_decision_is_not_a_rejection():
    st, clock = make_state()
    st.on_signals(signals(9, RecognitionSignals.DECIDED, [0.7, 0.1, 0.1, 0.1], elapsed=0.8))
    st.on_signals(signals(9, RecognitionSignals.IDLE))
    assert "decided before the console" in st.snapshot().recognition.last_episode
    assert not any("without a decision" in e.text for e in st.entries_since(0))


def test_recognizer_parameters_set_rest_duration():
    st, clock = make_state(rest_duration=0.3)
    st.set_recognizer_params(
        {
            "segmentation": {"rest_duration": 0.5, "max_episode_duration": 4.0},
            "upsilon": 2.5,
            "model_path": "test/data/model_reaching",
        }
    )
    assert st.rest_duration == 0.5 and st.max_episode_duration == 4.0
    r = st.snapshot().recognition
    assert r.threshold == 2.5 and r.model == "test/data/model_reaching"
    run_episode(st, clock, 1, n_frames=45, decide_at=12)
    assert st.snapshot().recognition.decision.motion_duration == pytest.approx(44 / 30 - 0.5)


def marker_frame(seq, visible=(True, True, True)):
    return MarkerFrame(
        sequence=seq,
        device_time=seq / 30,
        names=["wrist", "LO", "RO"],
        tcm_ids=[1, 1, 1],
        led_ids=[1, 2, 3],
        positions=[Point(0.1, 0.2, 0.3), Point(0.4, 0.2, 1.1), Point(math.nan, math.nan, math.nan)],
        visible=list(visible),
    )


def test_marker_frames_rate_visibility_and_drops():
    st, clock = make_state()
    for seq in list(range(10)) + list(range(13, 20)):  # 3 frames missing in the driver sequence
        clock.t += 1 / 30
        st.on_marker_frame(marker_frame(seq, (True, True, False)))
    m = st.snapshot().mocap
    assert m.frames == 17 and m.drops == 3 and m.drops_window == 3 and m.restarts == 0
    assert (m.visible, m.total) == (2, 3)
    assert [mk.name for mk in m.markers] == ["wrist", "LO", "RO"] and not m.markers[2].visible
    text = render.render_plain(st.snapshot())
    assert "2/3 markers" in text and "3 frames" in text and "not visible" in text and "+0.100" in text
    st.on_marker_frame(marker_frame(0))
    assert st.snapshot().mocap.restarts == 1
    clock.t += 1.5
    assert "STALE" in render.render_plain(st.snapshot())


def diag(name, level, message, values=None):
    return DiagnosticStatus(
        level=level, name=name, message=message, values=[KeyValue(k, str(v)) for k, v in (values or {}).items()]
    )


def test_diagnostics_fill_panels_and_log_level_changes():
    st, _ = make_state(recognizer_node="/recognizer", controller_node="/icub_controller")
    arr = DiagnosticArray(
        status=[
            diag(
                "recognizer: input",
                DiagnosticStatus.OK,
                "receiving at 30.0 Hz",
                {"Dropped upstream (sequence gaps)": 2, "Dropped here (queue overflow)": 0},
            ),
            diag(
                "recognizer: driver", DiagnosticStatus.OK, "driver connected (udp)", {"Device input rate (Hz)": "30.00"}
            ),
            diag(
                "recognizer: episodes",
                DiagnosticStatus.OK,
                "idle",
                {
                    "Threshold (Upsilon)": "2.5",
                    "Model": "/m/x",
                    "Behaviours": "R, D, L",
                    "Mode": "paper",
                    "Change pending (applies at episode end)": "True",
                },
            ),
            diag(
                "icub_controller: safety",
                DiagnosticStatus.WARN,
                "disarmed",
                {"backend": "mock", "armed": "False", "estop": "False", "estop_reason": ""},
            ),
            diag("some_other_node: thing", DiagnosticStatus.ERROR, "not ours"),
        ]
    )
    st.on_diagnostics(arr)
    snap = st.snapshot()
    assert snap.mocap.input_level == "OK" and snap.mocap.driver_message == "driver connected (udp)"
    r = snap.recognition
    assert r.threshold == 2.5 and r.model == "/m/x" and r.behaviours == ["R", "D", "L"] and r.pending_change
    assert snap.robot.backend == "mock" and snap.robot.armed is False and snap.robot.safety_level == "WARN"
    assert snap.selection.behaviours[:3] == ["R", "D", "L"]
    assert not any("not ours" in e.text for e in st.entries_since(0))
    seq = st.entries_since(0)[-1].seq
    arr.status[0] = diag("recognizer: input", DiagnosticStatus.ERROR, "stale: no frame for 2.0 s")
    st.on_diagnostics(arr)
    new = st.entries_since(seq)
    assert len(new) == 1 and new[0].level == "error" and "stale" in new[0].text
    assert "ERROR stale" in render.render_plain(st.snapshot())


def test_robot_topics_and_reaction_events():
    st, clock = make_state()
    st.on_armed(Bool(True))
    st.on_estopped(Bool(False))
    st.on_joint_states(
        JointState(name=["neck_pitch", "r_elbow"], position=[math.radians(10), math.radians(-45)], velocity=[0.0, 0.1])
    )
    st.on_face_state(
        FaceState(left_eyebrow="sur", right_eyebrow="sur", mouth="hap", eyelids="neu", eyelids_open=True, blinks=3)
    )
    st.on_reaction_event(
        ReactionEvent(kind=ReactionEvent.STARTED, reaction_id=2, episode=5, behaviour="R", object="LO")
    )
    st.on_reaction_event(
        ReactionEvent(
            kind=ReactionEvent.STEP,
            reaction_id=2,
            episode=5,
            behaviour="R",
            object="LO",
            step="look_at_object",
            step_kind="gaze",
            step_index=1,
            part="head",
            detail="gaze to LO",
        )
    )
    rb = st.snapshot().robot
    assert rb.armed is True and rb.estopped is False
    assert rb.reaction.startswith("reaction 2 (R/LO") and "look_at_object" in rb.step
    assert [j.name for j in rb.joints] == ["neck_pitch", "r_elbow"]
    text = render.render_plain(st.snapshot())
    assert "ARMED" in text and "+10.0" in text and "-45.0" in text and "look_at_object" in text
    st.on_reaction_event(ReactionEvent(kind=ReactionEvent.DONE, reaction_id=2, episode=5, behaviour="R", object="LO"))
    st.on_estopped(Bool(True))
    rb = st.snapshot().robot
    assert rb.reaction == "" and rb.estopped is True
    assert "LATCHED" in render.render_plain(st.snapshot())
    assert any(e.level == "error" and "E-STOP" in e.text for e in st.entries_since(0))


def test_link_transitions_are_logged_and_shown():
    st, _ = make_state()
    st.set_master("http://127.0.0.1:1/", False, "connection refused")
    snap = st.snapshot()
    assert "NOT REACHABLE" in render.render_status(snap.link).plain
    assert "not reachable" in render.render_plain(snap)
    st.set_master("http://127.0.0.1:1/", True, "pid 1")
    st.set_node("recognizer", "up", "pid 2")
    st.set_node("recognizer", "dead", "registered at http://x:1/ but connection refused")
    texts = [e.text for e in st.entries_since(0)]
    assert any("not reachable" in t for t in texts) and any("is reachable" in t for t in texts)
    assert any("recognizer node /recognizer died" in t for t in texts)
    snap = st.snapshot()
    assert "DEAD" in render.render_status(snap.link).plain
    assert "died" in render.render_plain(snap)
    with pytest.raises(ValueError):
        st.set_node("camera", "up")
    with pytest.raises(ValueError):
        st.log("loud", "x", "y")


def test_selection_cycles_through_choices():
    st, _ = make_state()
    st.set_choices(["R", "D", "L"], ["LO", "RO"])
    sel = st.snapshot().selection
    assert (sel.behaviour, sel.object) == ("R", "LO")
    assert [st.cycle_selection("behaviour") for _ in range(3)] == ["D", "L", "R"]
    assert st.cycle_selection("object") == "RO"
    st.set_model_shown("/m", ["W", "R"])  # model behaviours come first, configured ones follow
    assert st.snapshot().selection.behaviours == ["W", "R", "D", "L"]


def test_bar_text_lengths():
    assert render.bar_text(0.0, 10) == " " * 10
    assert render.bar_text(1.0, 10) == "█" * 10
    assert render.bar_text(0.5, 10) == "█" * 5 + " " * 5
    assert render.bar_text(0.55, 10).startswith("█" * 5 + "▌")
    assert render.bar_text(math.nan, 4) == " " * 4
    assert len(render.bar_text(2.0, 7)) == 7


def test_traffic_at_rest_marks_no_panel_changed_but_motion_does():
    """What keeps the console idle: noise-level changes wait for the app's periodic redraw."""
    st, clock = make_state(recognizer_node="/recognizer", controller_node="/icub_controller")
    joints = JointState(name=["neck_pitch", "neck_yaw"], position=[0.10, -0.20], velocity=[0.0, 0.0])
    arr = DiagnosticArray(status=[diag("recognizer: input", DiagnosticStatus.OK, "receiving at 30.0 Hz")])
    st.on_marker_frame(marker_frame(0))
    st.on_signals(signals(1, RecognitionSignals.IDLE))
    st.on_joint_states(joints)
    st.on_diagnostics(arr)
    before = st.versions
    for seq in range(1, 60):  # two seconds at rest: 1 mm noise, IDLE signals, still joints
        clock.t += 1 / 30
        frame = marker_frame(seq)
        frame.positions[0].x += 0.001 * (-1) ** seq
        st.on_marker_frame(frame)
        st.on_signals(signals(1, RecognitionSignals.IDLE))
        if seq % 3 == 0:
            joints.position = [0.10 + 0.001 * (-1) ** seq, -0.20]
            st.on_joint_states(joints)
        if seq % 30 == 0:
            st.on_diagnostics(arr)
    after = st.versions
    assert {k: after[k] - before[k] for k in ("mocap", "recognition", "robot")} == {
        "mocap": 0,
        "recognition": 0,
        "robot": 0,
    }
    assert st.snapshot().mocap.frames == 60  # the data itself is current (shown at the periodic redraw)
    frame = marker_frame(60)
    frame.positions[0].x += 0.02  # the wrist moves 2 cm
    st.on_marker_frame(frame)
    st.on_signals(signals(2, RecognitionSignals.OBSERVING, [0.4, 0.2, 0.2, 0.2], elapsed=0.03, frames=1))
    joints.position = [0.10, -0.15]
    st.on_joint_states(joints)
    arr.status[0] = diag("recognizer: input", DiagnosticStatus.WARN, "rate low")
    st.on_diagnostics(arr)
    moved = st.versions
    assert all(moved[k] > after[k] for k in ("mocap", "recognition", "robot"))


def _diag(level=0, message="receiving at 30.0 Hz"):
    from dmp_recognition.testing.console_fake import diagnostics_message

    return diagnostics_message(
        [
            ("recognizer: input", level, message, {"Input rate (Hz)": "30.0"}),
            ("recognizer: driver", level, "driver connected", {"Connection": "connected"}),
            ("icub_controller: safety", level, "armed", {"armed": True, "estop": False}),
        ]
    )


def test_diagnostics_lines_go_stale_without_fresh_statuses():
    st, clock = make_state(diagnostics_timeout=3.0)
    snap = st.snapshot()
    assert snap.mocap.input_level == "" and snap.robot.safety_level == ""  # never received: not shown
    st.on_diagnostics(_diag())
    clock.t += 2.5
    snap = st.snapshot()
    assert (snap.mocap.input_level, snap.mocap.driver_level, snap.robot.safety_level) == ("OK", "OK", "OK")
    clock.t += 1.0  # 3.5 s without a status
    snap = st.snapshot()
    assert (snap.mocap.input_level, snap.mocap.driver_level, snap.robot.safety_level) == ("STALE",) * 3
    assert snap.mocap.input_message == "no diagnostics for 4 s (last: OK receiving at 30.0 Hz)"
    assert st.mocap.input_level == "OK"  # the last status itself is kept
    st.on_diagnostics(_diag())  # fresh again
    assert st.snapshot().mocap.input_level == "OK"


def test_diagnostics_lines_are_stale_at_once_when_the_master_goes_down():
    st, clock = make_state(diagnostics_timeout=3.0)
    st.set_master("http://m:11311/", True)
    st.on_diagnostics(_diag())
    clock.t += 0.1
    st.set_master("http://m:11311/", False, "connection refused")
    snap = st.snapshot()
    assert snap.mocap.input_level == "STALE" and snap.robot.safety_level == "STALE"
    assert snap.mocap.driver_message.startswith("no diagnostics since the ROS master went down")
    st.set_master("http://m:11311/", True)  # the master is back, no node publishes yet
    clock.t += 0.1
    assert st.snapshot().robot.safety_level == "STALE"
    versions = st.versions["mocap"]
    st.on_diagnostics(_diag())  # the same statuses as before the restart: redrawn
    assert st.snapshot().mocap.input_level == "OK" and st.versions["mocap"] > versions
