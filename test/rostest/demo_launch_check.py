#!/usr/bin/env python3
"""rostest node (demo_launch.test): launch/demo.launch runs the VZ4000 simulator (pseudo-terminal) -> driver ->
LCM -> recognizer -> mock iCub. Checks that decisions appear on /recognizer/decision with sane contents, that
signals, bridged marker frames, TF, rviz markers and diagnostics (driver connected) are published, that the mock
iCub reacts, and that the services answer (reset, set_threshold, load_model with good and bad input)."""

import os
import subprocess
import threading
import time
import unittest

import lcm
import numpy as np
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from dmp_recognition.msg import Decision, MarkerFrame, ReactionEvent, RecognitionSignals
from dmp_recognition.srv import LoadModel, SetThreshold
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from dmp_recognition.testing.recognizer_testing import frame_message

NODE = "/recognizer"
OBJECTS = {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)}  # generated reaching set
OBJECT_TOLERANCE_M = 0.05
MIN_DECISIONS = 2
NODE_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts", "recognizer_node")


class DemoLaunchCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("demo_launch_check")
        cls.speed = float(rospy.get_param("~speed", 1.0))
        cls.timeout = float(rospy.get_param("~timeout", 40.0))
        cls.lock = threading.Lock()
        cls.got = {"decision": [], "signals": [], "frames": [], "viz": [], "diag": [], "events": []}

        def keep(key, stamp_recv=False):
            def cb(m):
                with cls.lock:
                    cls.got[key].append((m, time.time()) if stamp_recv else m)

            return cb

        rospy.Subscriber(f"{NODE}/decision", Decision, keep("decision"), queue_size=100)
        rospy.Subscriber(f"{NODE}/signals", RecognitionSignals, keep("signals", True), queue_size=1000)
        rospy.Subscriber(f"{NODE}/marker_frames", MarkerFrame, keep("frames"), queue_size=1000)
        rospy.Subscriber(f"{NODE}/visualization", MarkerArray, keep("viz"), queue_size=100)
        rospy.Subscriber("/diagnostics", DiagnosticArray, keep("diag"), queue_size=100)
        rospy.Subscriber("/icub_controller/events", ReactionEvent, keep("events"), queue_size=100)
        cls.tf_buffer = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf_buffer)
        rospy.wait_for_service(f"{NODE}/reset", timeout=30.0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < cls.timeout and not rospy.is_shutdown():
            with cls.lock:
                if len(cls.got["decision"]) >= MIN_DECISIONS and cls.got["events"]:
                    break
            time.sleep(0.1)
        with cls.lock:
            cls.diag_before_tests = cls._latest(cls.got["diag"])  # before any test injects bad input

    @staticmethod
    def _latest(arrays) -> dict:
        latest = {}
        for arr in arrays:
            for s in arr.status:
                latest[s.name] = s
        return latest

    def items(self, key):
        with self.lock:
            return list(self.got[key])

    def test_decisions_appear(self):
        decisions = self.items("decision")
        self.assertGreaterEqual(len(decisions), MIN_DECISIONS, "decisions on /recognizer/decision")
        episodes = [d.episode for d in decisions]
        self.assertEqual(len(episodes), len(set(episodes)), "one decision per episode")
        for d in decisions:
            self.assertIn(d.behaviour, ("R", "D", "L"))
            self.assertIn(d.object, OBJECTS)
            self.assertEqual(d.header.frame_id, "world")
            self.assertAlmostEqual(d.threshold, 1.9)
            self.assertGreater(d.ratio, d.threshold)
            self.assertGreater(d.latency, 0.0)
            self.assertGreater(d.frames, 1)
            self.assertEqual(d.mode, "paper")
            p = np.array([d.object_position.x, d.object_position.y, d.object_position.z])
            self.assertLess(np.linalg.norm(p - np.array(OBJECTS[d.object])), OBJECT_TOLERANCE_M)

    def test_signals_and_frames(self):
        sig = self.items("signals")
        self.assertGreater(len(sig), 100)
        self.assertTrue(any(m.state == RecognitionSignals.OBSERVING for m, _ in sig))
        frames = self.items("frames")
        self.assertGreater(len(frames), 100)
        # one signal per bridged frame, stamped with its frame's time: checked on the stamps (the stream's own
        # clock), not on arrival times, so a loaded machine delays the messages but cannot fail the test
        sig_stamps = {m.header.stamp.to_nsec() for m, _ in sig}
        frame_stamps = [f.header.stamp.to_nsec() for f in frames]
        lo, hi = max(min(sig_stamps), frame_stamps[0]), min(max(sig_stamps), frame_stamps[-1])
        window = [s for s in frame_stamps if lo <= s <= hi]
        self.assertGreater(len(window), 100)
        missing = [s for s in window if s not in sig_stamps]
        self.assertLessEqual(
            len(missing), 0.02 * len(window), f"{len(missing)} of {len(window)} frames without signals"
        )
        intervals = np.diff(sorted(sig_stamps)) * 1e-9
        self.assertAlmostEqual(float(np.median(intervals)), float(np.median(np.diff(window) * 1e-9)), delta=1e-3)
        self.assertEqual(list(frames[-1].names), ["wrist", "LO", "RO"])
        self.assertEqual(len(frames[-1].positions), 3)

    def test_tf_and_visualization(self):
        tf = self.tf_buffer.lookup_transform("world", "object_LO", rospy.Time(0), rospy.Duration(5.0))
        self.assertAlmostEqual(tf.transform.translation.y, OBJECTS["LO"][1], delta=OBJECT_TOLERANCE_M)
        self.tf_buffer.lookup_transform("world", "wrist", rospy.Time(0), rospy.Duration(5.0))
        namespaces = {mk.ns for arr in self.items("viz") for mk in arr.markers}
        self.assertTrue({"objects", "observed", "hypotheses"} <= namespaces, namespaces)

    def test_diagnostics(self):
        latest = self.diag_before_tests
        for name in ("input", "latency", "markers", "episodes", "driver"):
            self.assertIn(f"recognizer: {name}", latest)
        drv = latest["recognizer: driver"]
        self.assertEqual(drv.level, DiagnosticStatus.OK, drv.message)
        self.assertIn("connected", drv.message)
        self.assertEqual(latest["recognizer: input"].level, DiagnosticStatus.OK, latest["recognizer: input"].message)

    def test_mock_robot_reacts(self):
        self.assertGreater(len(self.items("events")), 0, "the mock iCub reacted to a decision")

    def test_services(self):
        set_thr = rospy.ServiceProxy(f"{NODE}/set_threshold", SetThreshold)
        bad = set_thr(0.5)
        self.assertFalse(bad.success)
        self.assertIn(">= 1", bad.message)
        ok = set_thr(1.9)
        self.assertTrue(ok.success, ok.message)
        load = rospy.ServiceProxy(f"{NODE}/load_model", LoadModel)
        r = load("/nonexistent/model")
        self.assertFalse(r.success)
        self.assertIn("/nonexistent/model", r.message)
        r = load("test/data/model_reaching")
        self.assertTrue(r.success, r.message)
        self.assertEqual(list(r.behaviours), ["R", "D", "L"])
        reset = rospy.ServiceProxy(f"{NODE}/reset", Trigger)()
        self.assertTrue(reset.success)
        self.assertIn("episode", reset.message)

    def latest_diagnostics(self) -> dict:
        return self._latest(self.items("diag"))

    def test_bad_input_is_counted_and_survived(self):
        """Garbage, an out-of-order frame, a frame 5 s in the future with an unknown marker (a jump forward beyond
        ~input/max_frame_gap, and the next real frame then far in the past: a time reset): all counted in
        /diagnostics, and the node keeps publishing."""
        url = rospy.get_param(f"{NODE}/input/lcm_url")
        channel = rospy.get_param(f"{NODE}/input/channel")
        last = self.items("frames")[-1]
        markers = {n: np.array([p.x, p.y, p.z]) for n, p in zip(last.names, last.positions)}
        stamp_us = last.header.stamp.to_nsec() // 1000
        lc = lcm.LCM(url)
        for k in range(5):
            lc.publish(channel, b"not a marker frame " * k)
        lc.publish(channel, frame_message(last.sequence, stamp_us, last.device_time - 0.01, markers).encode())
        time.sleep(0.1)
        ghost = dict(markers, ghost=np.zeros(3))
        lc.publish(channel, frame_message(last.sequence, stamp_us, last.device_time + 5.0, ghost).encode())
        n0 = len(self.items("signals"))
        deadline = time.monotonic() + 10.0
        vals = {}
        while time.monotonic() < deadline:
            # each task's own values: the driver task has keys of the same name ("Time resets") for the driver
            tasks = self.latest_diagnostics()
            vals = {kv.key: kv.value for name in ("input", "markers") for kv in tasks[f"recognizer: {name}"].values}
            jumps = sum(int(v) for k, v in vals.items() if k.startswith("Time jumps"))
            if (
                int(vals.get("Undecodable messages", 0)) >= 5
                and int(vals.get("Out-of-order frames", 0)) >= 1
                and jumps >= 1
                and int(vals.get("Time resets", 0)) >= 1
                and "ghost" in vals.get("Unknown markers", "")
            ):
                break
            time.sleep(0.2)
        else:
            self.fail(f"bad input not reported in /diagnostics: {vals}")
        time.sleep(0.5)
        self.assertGreater(len(self.items("signals")), n0 + 5, "the node keeps publishing")

    def run_bad_node(self, *params):
        env = dict(os.environ)
        proc = subprocess.run(
            [NODE_SCRIPT, "__name:=bad_recognizer", *params], env=env, capture_output=True, text=True, timeout=60
        )
        return proc.returncode, proc.stdout + proc.stderr

    def test_startup_errors_are_clear(self):
        rc, out = self.run_bad_node()
        self.assertEqual(rc, 2, out)
        self.assertIn("~model_path is required", out)
        self.assertNotIn("Traceback", out)
        rc, out = self.run_bad_node("_model_path:=test/data/model_reaching", "_mode:=fancy")
        self.assertEqual(rc, 2, out)
        self.assertIn("'fancy' is not a recognizer mode; available: paper", out)
        rc, out = self.run_bad_node("_model_path:=test/data/model_reaching", "_upsilon:=0.5")
        self.assertEqual(rc, 2, out)
        self.assertIn("~upsilon: must be >= 1", out)


if __name__ == "__main__":
    rostest.rosrun("dmp_recognition", "demo_launch_check", DemoLaunchCheck)
