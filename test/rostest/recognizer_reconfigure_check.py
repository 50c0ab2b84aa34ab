#!/usr/bin/env python3
"""rostest node (recognizer_reconfigure.test): Upsilon and the speed threshold changed at run time through the
recognizer's dynamic_reconfigure server apply to the replayed bag: every decision carries the new threshold and
the decisions equal the offline EpisodeRunner's with the new values (and differ from nothing: at least 4)."""

import math
import threading
import time
import unittest

import rospy
import rostest
from dmp_recognition.msg import Decision
from dynamic_reconfigure.client import Client
from std_srvs.srv import Trigger, TriggerResponse

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.testing.recognizer_testing import offline_episodes

NODE = "/recognizer"
QUIET_S = 3.0


class RecognizerReconfigureCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import recognizer_replay_check as replay  # same folder: the bag reader

        rospy.init_node("recognizer_reconfigure_check")
        cls.upsilon = float(rospy.get_param("~upsilon"))
        cls.speed_threshold = float(rospy.get_param("~speed_threshold"))
        timeout = float(rospy.get_param("~timeout", 45.0))
        rospy.wait_for_service(f"{NODE}/reset", timeout=30.0)
        client = Client(f"{NODE}/reconfigure", timeout=30.0)
        cls.answer = client.update_configuration({"upsilon": cls.upsilon, "speed_threshold": cls.speed_threshold})
        cls.params = load_params(rospy.get_param(NODE))
        frames = replay.read_bag(rospy.get_param("~bag"))
        cls.n_frames = len(frames)
        t_of = {u: (dev if math.isfinite(dev) else u * 1e-6) for u, dev, _ in frames}
        cls.t_of = t_of
        p, s = cls.params, cls.params.segmentation
        lib = BehaviourLibrary.load(p.model_folder)
        cls.expected, _ = offline_episodes(
            [(t_of[u], m) for u, _, m in frames],
            lib,
            make_recognizer,
            mode=p.mode,
            threshold=cls.upsilon,
            rollout_rate_hz=p.rollout_rate_hz,
            rollout_horizon=p.rollout_horizon,
            speed_threshold=cls.speed_threshold,
            confirm_frames=s.confirm_frames,
            rest_duration=s.rest_duration,
            velocity_window=s.velocity_window,
            max_episode_duration=s.max_episode_duration,
            track_loss_reset=s.track_loss_reset,
            wrist=p.wrist_marker,
            objects=p.objects,
            mode_params=p.mode_params,
        )
        cls.lock = threading.Lock()
        cls.decisions, cls.last = [], [time.time()]
        sub = rospy.Subscriber(f"{NODE}/decision", Decision, cls._on_decision, queue_size=1000, tcp_nodelay=True)
        deadline = time.monotonic() + 20.0
        while sub.get_num_connections() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        cls.ready = rospy.Service("~ready", Trigger, lambda _r: TriggerResponse(success=True, message="ready"))
        duration = (frames[-1][0] - frames[0][0]) * 1e-6 / 3.0 if frames else 0.0
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout and not rospy.is_shutdown():
            if time.monotonic() - t0 > duration + 2.0 and time.time() - cls.last[0] > QUIET_S:
                break
            time.sleep(0.1)

    @classmethod
    def _on_decision(cls, m):
        with cls.lock:
            cls.decisions.append(m)
            cls.last[0] = time.time()

    def test_server_answers_with_the_new_values(self):
        self.assertEqual(self.answer["upsilon"], self.upsilon)
        self.assertEqual(self.answer["speed_threshold"], self.speed_threshold)

    def test_decisions_use_the_new_values(self):
        with self.lock:
            got = [
                (d.episode, self.t_of.get(d.header.stamp.to_nsec() // 1000), d.behaviour, d.object)
                for d in self.decisions
            ]
            thresholds = {d.threshold for d in self.decisions}
        self.assertGreaterEqual(len(self.expected), 4)
        self.assertEqual(got, self.expected)
        self.assertEqual(thresholds, {self.upsilon})


if __name__ == "__main__":
    rostest.rosrun("dmp_recognition", "recognizer_reconfigure_check", RecognizerReconfigureCheck)
