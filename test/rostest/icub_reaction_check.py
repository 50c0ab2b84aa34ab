#!/usr/bin/env python3
"""rostest node: a Decision makes the mock iCub react (events in order, eyebrows raised, head and arm joint states
move toward the object), then the e-stop latches and refuses decisions until reset and re-armed; diagnostics carry
the safety state and the frequency checks, events and face states carry their frame ids."""

import math
import threading
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from dmp_recognition.msg import Decision, FaceState, ReactionEvent
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

NODE = "/icub_controller"


class IcubReactionCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("icub_reaction_check")
        cls.lock = threading.Lock()
        cls.events, cls.states, cls.faces = [], [], []
        rospy.Subscriber(f"{NODE}/events", ReactionEvent, lambda m: cls._add(cls.events, m), queue_size=100)
        rospy.Subscriber("/joint_states", JointState, lambda m: cls._add(cls.states, m), queue_size=100)
        rospy.Subscriber(f"{NODE}/face_state", FaceState, lambda m: cls._add(cls.faces, m), queue_size=100)
        cls.armed = []
        rospy.Subscriber(f"{NODE}/armed", Bool, lambda m: cls._add(cls.armed, m.data))
        cls.diags = []
        rospy.Subscriber("/diagnostics", DiagnosticArray, lambda m: cls._add(cls.diags, m), queue_size=100)
        cls.pub = rospy.Publisher("/recognizer/decision", Decision, queue_size=10)

    @classmethod
    def _add(cls, lst, m):
        with cls.lock:
            lst.append(m)

    def wait_for(self, pred, timeout, what):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout and not rospy.is_shutdown():
            with self.lock:
                if pred():
                    return
            time.sleep(0.02)
        self.fail(f"timed out after {timeout} s waiting for {what}")

    def decision(self, behaviour, obj, episode):
        m = Decision(behaviour=behaviour, object=obj, episode=episode, threshold=1.9, ratio=2.0, mode="paper")
        m.header.stamp = rospy.Time.now()
        m.header.frame_id = "world"
        m.object_position = Point(0.45, 0.17 if obj == "LO" else -0.17, 1.15)
        return m

    def test_decision_reaction_and_estop(self):
        self.wait_for(lambda: len(self.states) > 5 and self.pub.get_num_connections() > 0, 20.0, "joint states")
        with self.lock:
            js0 = self.states[-1]
        names = list(js0.name)
        self.assertEqual(len(names), 22)
        for n in ("neck_yaw", "eyes_vergence", "r_shoulder_pitch", "r_pinky"):
            self.assertIn(n, names)
        yaw_i, roll_i = names.index("neck_yaw"), names.index("r_shoulder_roll")
        self.pub.publish(self.decision("R", "LO", 1))
        self.wait_for(lambda: any(e.kind == ReactionEvent.STARTED for e in self.events), 5.0, "reaction start")
        # eyebrows raised, head turned to LO (robot's right: negative yaw), arm to LO's robot-right side
        self.wait_for(
            lambda: any(f.left_eyebrow == "sur" and f.right_eyebrow == "sur" for f in self.faces),
            5.0,
            "eyebrows raised",
        )
        self.wait_for(
            lambda: self.states[-1].position[yaw_i] < js0.position[yaw_i] - math.radians(10),
            5.0,
            "head turning toward LO",
        )
        self.wait_for(
            lambda: self.states[-1].position[roll_i] > js0.position[roll_i] + math.radians(20),
            5.0,
            "arm moving out to LO's robot-right side",
        )
        self.wait_for(lambda: any(e.kind == ReactionEvent.DONE for e in self.events), 15.0, "reaction done")
        with self.lock:
            steps = [e.step for e in self.events if e.kind == ReactionEvent.STEP]
            ev = list(self.events)
        self.assertEqual(steps[:4], ["surprise", "blink", "look_at_object", "counter_action:arm_LO_robot_right"])
        look = next(e for e in ev if e.step == "look_at_object")
        self.assertTrue(look.has_target_point)
        self.assertAlmostEqual(look.target_point.x, -0.50, places=3)  # world (0.45, .17, 1.15) -> root frame
        self.assertAlmostEqual(look.target_point.y, 0.17, places=3)
        self.assertTrue(any(f.blinks >= 1 for f in self.faces))
        self.assertEqual(look.header.frame_id, "root_link")
        self.assertEqual(self.faces[-1].header.frame_id, "head")

        def statuses():
            return {
                s.name.split(": ", 1)[-1]: s
                for d in self.diags
                for s in d.status
                if s.name.startswith("icub_controller: ")
            }

        self.wait_for(
            lambda: {"safety", "controller loop", "joint_states topic status"} <= set(statuses()),
            10.0,
            "diagnostics with the safety task and both frequency checks",
        )
        st = statuses()
        self.assertEqual(st["safety"].hardware_id, "mock backend")
        self.assertIn("estop_delivered", {kv.key for kv in st["safety"].values})
        self.assertIn("Actual frequency (Hz)", {kv.key for kv in st["joint_states topic status"].values})

        # e-stop (service) latches: decisions refused until reset and re-armed
        estop = rospy.ServiceProxy(f"{NODE}/estop", Trigger)
        reset = rospy.ServiceProxy(f"{NODE}/reset", Trigger)
        arm = rospy.ServiceProxy(f"{NODE}/arm", SetBool)
        self.assertTrue(estop().success)
        self.wait_for(lambda: self.armed and self.armed[-1] is False, 5.0, "armed=false after e-stop")
        n_before = len(self.events)
        self.pub.publish(self.decision("L", "RO", 2))
        self.wait_for(
            lambda: any(e.kind == ReactionEvent.REFUSED for e in self.events[n_before:]), 5.0, "refusal while e-stopped"
        )
        with self.lock:
            refused = [e for e in self.events[n_before:] if e.kind == ReactionEvent.REFUSED][0]
        self.assertIn("e-stop", refused.reason)
        self.assertFalse(arm(True).success)  # cannot arm while latched
        self.assertTrue(reset().success)
        self.assertTrue(arm(True).success)
        n_before = len(self.events)
        self.pub.publish(self.decision("L", "RO", 3))
        self.wait_for(
            lambda: any(e.kind == ReactionEvent.STARTED for e in self.events[n_before:]),
            5.0,
            "reaction after reset + arm",
        )


if __name__ == "__main__":
    rostest.rosrun("dmp_recognition", "icub_reaction_check", IcubReactionCheck)
