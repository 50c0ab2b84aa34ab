"""Operator console over real ROS: an own master on a free port, a fake recognizer and a fake iCub controller
(rospy nodes in child processes, with the real node names, services and message types), and the console app
with its :class:`~dmp_recognition.console.ros_client.RosClient` in another child process, driven by textual's
pilot. Shows that keys call the right services over ROS, that signals from a topic reach the bars, that the
recognizer's parameters are read, and that a killed node and a lost master are reported (never a hang).

This file is also the child processes' script: ``python test_console_ros.py recognizer|controller|console``.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve()
LABELS = [("R", "LO"), ("R", "RO"), ("L", "LO"), ("L", "RO")]
REST_DURATION = 0.4  # set on the fake recognizer's parameter server; the console must read it
CHILD_TIMEOUT_S = 40.0
FAKE_LCM_URL = "udpm://239.255.76.67:24999?ttl=0"  # only read back by the console (nothing is published)


def _say(**kw) -> None:
    print(json.dumps(kw), flush=True)


# ------------------------------------------------------------------------------------------------ child: nodes
def _fake_recognizer() -> None:
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from dmp_recognition.msg import MarkerFrame, RecognitionSignals
    from dmp_recognition.srv import LoadModel, LoadModelResponse, SetThreshold, SetThresholdResponse
    from geometry_msgs.msg import Point
    from std_srvs.srv import Trigger, TriggerResponse

    rospy.init_node("recognizer")
    rospy.set_param("~segmentation", {"rest_duration": REST_DURATION, "max_episode_duration": 5.0})
    rospy.set_param("~upsilon", 1.9)
    rospy.set_param("~input", {"lcm_url": FAKE_LCM_URL, "channel": "VZ4000_FRAMES"})

    def reset(_req):
        _say(call="reset")
        return TriggerResponse(True, "episode 1 ended by reset (observing)")

    def set_threshold(req):
        _say(call="set_threshold", value=req.threshold)
        return SetThresholdResponse(True, True, f"Upsilon {req.threshold:g} applies now")

    def load_model(req):
        _say(call="load_model", path=req.model_path)
        return LoadModelResponse(True, True, f"model {req.model_path} applies now", ["R", "L"])

    services = [
        rospy.Service("~reset", Trigger, reset),
        rospy.Service("~set_threshold", SetThreshold, set_threshold),
        rospy.Service("~load_model", LoadModel, load_model),
    ]
    sig = rospy.Publisher("~signals", RecognitionSignals, queue_size=100)
    frames = rospy.Publisher("~marker_frames", MarkerFrame, queue_size=100)
    diag = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=10)
    _say(ready="recognizer", services=len(services))
    rate = rospy.Rate(30)
    k = 0
    while not rospy.is_shutdown():
        k += 1
        s0 = 0.3 + 0.4 * ((k % 30) / 30)
        m = RecognitionSignals(
            episode=1,
            state=RecognitionSignals.OBSERVING,
            mode="paper",
            elapsed=k / 30,
            frames=k,
            behaviours=[b for b, _ in LABELS],
            objects=[o for _, o in LABELS],
            signals=[s0] + [(1 - s0) / 3] * 3,
            cumulative_errors=[0.0] * 4,
        )
        m.header.stamp = rospy.Time.now()
        sig.publish(m)
        frames.publish(
            MarkerFrame(
                sequence=k,
                device_time=k / 30,
                names=["wrist", "LO"],
                tcm_ids=[1, 1],
                led_ids=[1, 2],
                positions=[Point(0.1, 0.2, 0.3), Point(0.45, 0.17, 1.15)],
                visible=[True, True],
            )
        )
        if k % 30 == 0:
            diag.publish(
                DiagnosticArray(
                    status=[
                        DiagnosticStatus(
                            level=0,
                            name="recognizer: episodes",
                            message="observing",
                            values=[
                                KeyValue("Threshold (Upsilon)", "1.9"),
                                KeyValue("Model", "/fake/model"),
                                KeyValue("Behaviours", "R, L"),
                            ],
                        )
                    ]
                )
            )
        rate.sleep()


def _fake_controller() -> None:
    import rospy
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool, SetBoolResponse, Trigger, TriggerResponse

    rospy.init_node("icub_controller")
    armed = rospy.Publisher("~armed", Bool, queue_size=1, latch=True)
    estopped = rospy.Publisher("~estopped", Bool, queue_size=1, latch=True)
    flags = {"armed": False, "estop": False}

    def publish():
        armed.publish(Bool(flags["armed"]))
        estopped.publish(Bool(flags["estop"]))

    def arm(req):
        _say(call="arm", data=bool(req.data))
        if req.data and flags["estop"]:
            return SetBoolResponse(False, "cannot arm: e-stop latched; reset first")
        flags["armed"] = bool(req.data)
        publish()
        return SetBoolResponse(True, "armed" if req.data else "disarmed")

    def estop(_req):
        _say(call="estop")
        flags.update(armed=False, estop=True)
        publish()
        return TriggerResponse(True, "e-stop latched")

    def reset(_req):
        _say(call="reset")
        flags["estop"] = False
        publish()
        return TriggerResponse(True, "e-stop reset; arm to move")

    services = [
        rospy.Service("~arm", SetBool, arm),
        rospy.Service("~estop", Trigger, estop),
        rospy.Service("~reset", Trigger, reset),
    ]
    publish()
    _say(ready="controller", services=len(services))
    rospy.spin()


# ------------------------------------------------------------------------------------------------ child: console
def _console(folder: str) -> None:
    import asyncio

    from dmp_recognition.console.config import config_from_dict
    from dmp_recognition.console.main import build_app
    from dmp_recognition.console.recording import RecorderSettings

    cfg = config_from_dict(
        {
            "ros": {"health_period": 0.3, "health_timeout": 0.2, "service_timeout": 2.0},
            "recording": {"folder": folder},
            "training": {"models_folder": folder},
        }
    )
    app = build_app(cfg, recorder_settings=RecorderSettings())
    result: dict = {}

    async def until(pilot, pred, timeout_s, what):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if pred():
                return
            await pilot.pause(0.05)
        raise AssertionError(f"timed out waiting for {what}; log: {[e.text for e in app.state.entries_since(0)][-12:]}")

    def ok_count() -> int:
        return sum(e.source == "command" and e.level == "ok" for e in app.state.entries_since(0))

    async def scenario():
        async with app.run_test(size=(160, 48)) as pilot:
            st = app.state

            def graph_up():
                link = st.snapshot().link
                return link.ros_ready and all(n.state == "up" for n in link.nodes.values())

            # started before the stack: the master is reported down, commands fail at once, nothing hangs
            await until(pilot, lambda: st.snapshot().link.master == "down", 10.0, "master reported down at start")
            await until(pilot, lambda: "NOT REACHABLE" in app.panel_text("status", width=220), 2.0, "status line")
            app.simulate_key("x")
            await until(
                pilot,
                lambda: any("episode reset FAILED: not connected to ROS" in e.text for e in st.entries_since(0)),
                2.0,
                "command refused while down",
            )
            _say(request="start_stack")
            await until(pilot, graph_up, 30.0, "ROS ready and both nodes up")
            _say(phase="graph up")
            seq_up = st.entries_since(0)[-1].seq
            # keys are sent with simulate_key: pilot.press waits for an idle CPU, which a console receiving
            # 60 messages/s never is (up to 2 s per key); each step waits for its answer instead
            box = app.query_one("#command")
            steps = [
                ("a", ""),
                ("d", ""),
                ("e", ""),
                ("r", ""),
                ("x", ""),
                ("u", "3.5"),
                ("l", "test/data/model_reaching"),
            ]
            for n, (key, typed) in enumerate(steps, 1):
                app.simulate_key(key)
                if typed:
                    await until(pilot, lambda: box.has_focus and box.value.endswith(" "), 5.0, f"{key} prefill")
                    box.value += typed
                    app.simulate_key("enter")
                await until(pilot, lambda n=n: ok_count() >= n, 5.0, f"answer to {key} {typed}")
            _say(phase="keys done")
            await until(
                pilot, lambda: len(app.shown_bars) == 4 and st.snapshot().mocap.frames > 10, 5.0, "signals in the bars"
            )
            await until(pilot, lambda: st.rest_duration == REST_DURATION, 5.0, "recognizer parameters")
            snap = st.snapshot()
            result["recognizer_source"] = st.recognizer_source
            result.update(
                bars=[label for label, _ in app.shown_bars],
                signal_rate=snap.recognition.rate_hz,
                armed=snap.robot.armed,
                estopped=snap.robot.estopped,
                threshold=snap.recognition.threshold,
                recognition_text=app.panel_text("recognition"),
                failures=[e.text for e in st.entries_since(seq_up) if "FAILED" in e.text],
            )
            _say(request="kill_recognizer")
            await until(
                pilot,
                lambda: st.snapshot().link.nodes["recognizer"].state in ("dead", "missing"),
                5.0,
                "recognizer reported dead",
            )
            result["recognizer_state"] = st.snapshot().link.nodes["recognizer"].state
            await until(pilot, lambda: "died" in app.panel_text("recognition"), 2.0, "recognizer panel note")
            result["recognizer_panel"] = app.panel_text("recognition")
            _say(request="kill_master")
            await until(pilot, lambda: st.snapshot().link.master == "down", 5.0, "master reported down")
            await until(pilot, lambda: "NOT REACHABLE" in app.panel_text("status", width=220), 2.0, "status line")
            result["status_line"] = app.panel_text("status", width=220)
            t0 = time.monotonic()
            app.simulate_key("a")
            await until(
                pilot,
                lambda: any("arm FAILED" in e.text for e in st.entries_since(0)),
                5.0,
                "arm failure without master",
            )
            result["arm_failure_s"] = time.monotonic() - t0
            result["arm_failure"] = [e.text for e in st.entries_since(0) if "arm FAILED" in e.text][-1]
            # a new master and recognizer: the console subscribes again by itself
            n0 = st.snapshot().recognition.messages
            _say(request="restart_stack")
            await until(
                pilot, lambda: st.snapshot().link.nodes["recognizer"].state == "up", 20.0, "recognizer up again"
            )
            await until(pilot, lambda: st.snapshot().recognition.messages > n0 + 30, 10.0, "signals again")
            result["resumed"] = True
            result["log"] = [e.text for e in st.entries_since(0)]

    asyncio.run(scenario())
    _say(result=result)


# ------------------------------------------------------------------------------------------------ the test
class Child:
    """A child process of this script; stdout JSON lines in a queue."""

    def __init__(self, role: str, env: dict, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE), role, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=True,
        )
        self.lines: queue.Queue = queue.Queue()
        self.seen: list = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.strip()
            if line.startswith("{"):
                self.lines.put(json.loads(line))

    def next(self, timeout_s: float) -> dict:
        try:
            msg = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            err = self.proc.stderr.read() if self.proc.poll() is not None else "(still running)"
            raise AssertionError(f"no message from {self.proc.args[2]} within {timeout_s} s; stderr: {err}") from None
        self.seen.append(msg)
        print(f"[{time.monotonic():.2f}] {self.proc.args[2]}: {msg}", flush=True)
        return msg

    def drain(self) -> list:
        while not self.lines.empty():
            self.seen.append(self.lines.get_nowait())
        return self.seen

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def test_console_over_real_ros(tmp_path):
    from dmp_recognition.testing.recognizer_testing import RosMaster

    master = RosMaster()  # port chosen now, started after the console
    env = dict(os.environ, ROS_HOME=str(tmp_path / "ros_home"), PYTHONUNBUFFERED="1", ROS_MASTER_URI=master.uri)
    console = Child("console", env, str(tmp_path / "console"))
    nodes: dict = {}
    try:
        assert console.next(CHILD_TIMEOUT_S) == {"request": "start_stack"}
    except BaseException:
        console.stop()
        raise
    with master:
        try:
            nodes = {role: Child(role, env) for role in ("recognizer", "controller")}
            for role, child in nodes.items():
                assert child.next(15.0).get("ready") == role
            while "phase" in console.next(CHILD_TIMEOUT_S):
                pass
            nodes["recognizer"].proc.kill()  # SIGKILL: still registered with the master, not answering
            nodes["recognizer"].proc.wait(5)
            assert console.next(CHILD_TIMEOUT_S) == {"request": "kill_master"}
            master.proc.terminate()
            master.proc.wait(5)
            assert console.next(CHILD_TIMEOUT_S) == {"request": "restart_stack"}
            again = RosMaster()
            again.port, again.uri = master.port, master.uri  # same URI: a restarted roscore
            with again:
                nodes["recognizer2"] = Child("recognizer", env)
                assert nodes["recognizer2"].next(15.0).get("ready") == "recognizer"
                msg = console.next(CHILD_TIMEOUT_S)
                assert "result" in msg, msg
                r = msg["result"]
                console.proc.wait(10)
        finally:
            for child in [*nodes.values(), console]:
                child.stop()
    calls = [m for m in nodes["controller"].drain() if "call" in m]
    assert calls == [
        {"call": "arm", "data": True},
        {"call": "arm", "data": False},
        {"call": "estop"},
        {"call": "reset"},
    ]
    calls = [m for m in nodes["recognizer"].drain() if "call" in m]
    assert calls[0] == {"call": "reset"} and calls[1] == {"call": "set_threshold", "value": 3.5}
    assert calls[2]["call"] == "load_model" and calls[2]["path"].endswith("test/data/model_reaching")
    assert r["failures"] == []
    assert r["recognizer_source"]["lcm_url"] == FAKE_LCM_URL  # the recorder listens where the recognizer does
    assert r["bars"] == ["R/LO", "R/RO", "L/LO", "L/RO"]
    assert r["signal_rate"] == pytest.approx(30.0, rel=0.25)
    assert r["armed"] is False and r["estopped"] is False  # latched topics after arm, disarm, e-stop, reset
    assert r["threshold"] in (3.5, 1.9)  # confirmed value; diagnostics may repeat 1.9
    assert "R/LO" in r["recognition_text"] and "█" in r["recognition_text"]
    assert r["recognizer_state"] == "dead"
    assert "died" in r["recognizer_panel"]
    assert "NOT REACHABLE" in r["status_line"]
    assert r["arm_failure_s"] < 3.0 and "not available" in r["arm_failure"]
    assert any("ROS master" in t and "lost" in t for t in r["log"])
    assert any("not reachable" in t for t in r["log"])  # at start, before the stack ran
    assert r["resumed"] and any("ROS master restarted" in t for t in r["log"])


if __name__ == "__main__":
    role = sys.argv[1]
    if role == "recognizer":
        _fake_recognizer()
    elif role == "controller":
        _fake_controller()
    elif role == "console":
        _console(sys.argv[2])
    else:
        raise SystemExit(f"unknown role {role!r}")
