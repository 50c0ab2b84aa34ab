#!/usr/bin/env python3
"""rostest node (recognizer_replay.test): the recorded LCM log (test/data/vz4000_reaching.lcmlog) is replayed by
launch/replay.launch (lcm-logplayer, driver-less) into the recognizer node; recognizer_bag.test plays the rosbag
made from that log (test/data/vz4000_reaching.bag) through launch/replay_bag.launch instead. Checks:

- every frame of the log gets exactly one ~signals message (stamped with the frame's driver time), at the
  replay's input rate;
- the node's decisions equal, exactly (episode, deciding frame, behaviour, object), those of the same frames run
  offline through EpisodeRunner with the node's parameters (read back from the parameter server);
- for every trial of the JSON sidecar that the paper mode gets right offline, the node's decision in that trial
  equals the trial's label; one decision per episode;
- the episodes the node rejects (REJECTED state: reject option, or rest check at the end of the motion) equal the
  offline ones; with ``~unknown_behaviours`` (behaviours left out of the node's library, recognizer_replay_unknown
  .test) every trial of those behaviours is rejected or decided only after half of its motion, and no trial of a
  known behaviour is rejected (the leave-one-behaviour-out criterion, online).

The replay starts only when this node advertises ~ready (replay.launch wait_for), i.e. after its subscribers
are connected, so no message is missed.
"""

import json
import math
import threading
import time
import unittest

import lcm
import numpy as np
import rospy
import rostest
from dmp_recognition.msg import Decision, RecognitionSignals
from std_srvs.srv import Trigger, TriggerResponse

from dmp_recognition.dmp.library import BehaviourLibrary
from dmp_recognition.ros.params import load_params
from dmp_recognition.ros.recognizer_node import make_recognizer
from dmp_recognition.testing.recognizer_testing import offline_episodes
from dmp_recognition_lcm import marker_frame_t

NODE = "/recognizer"
MIN_OFFLINE_CORRECT = 0.75  # the check is only meaningful if the paper mode gets most trials right offline
RATE_TOLERANCE = 0.15  # relative, signal arrival rate vs the replayed frames' arrival rate
QUIET_S = 3.0  # no new signal for this long after the expected count: the replay is over


def read_bag(path):
    """Marker frames of a rosbag of dmp_recognition/MarkerFrame (recognizer_bag.test), as :func:`read_log`."""
    import rosbag

    from dmp_recognition.ros.marker_input import msg_to_frame

    out = []
    with rosbag.Bag(path) as bag:
        for _topic, msg, _t in bag.read_messages():
            f = msg_to_frame(msg)
            markers = {
                n: (np.asarray(p, dtype=float) if v else np.full(3, np.nan))
                for n, p, v in zip(f.names, f.position, f.visible)
                if n
            }
            out.append((int(f.utime), float(f.device_time), markers))
    return out


def read_log(path, channel):
    """Decoded marker frames of ``channel``: list of (utime, device_time, {name: (3,) or NaN}); a ``.bag`` path
    is read with :func:`read_bag`."""
    if str(path).endswith(".bag"):
        return read_bag(path)
    out = []
    log = lcm.EventLog(path, "r")
    try:
        for ev in log:
            if ev.channel != channel:
                continue
            m = marker_frame_t.decode(ev.data)
            markers = {
                n: (np.asarray(p, dtype=float) if v else np.full(3, np.nan))
                for n, p, v in zip(m.name, m.position, m.visible)
                if n
            }
            out.append((int(m.utime), float(m.device_time), markers))
    finally:
        log.close()
    return out


class RecognizerReplayCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("recognizer_replay_check")
        cls.log = rospy.get_param("~log")
        cls.sidecar = json.load(open(rospy.get_param("~sidecar"), encoding="utf-8"))
        cls.speed = float(rospy.get_param("~speed"))
        timeout = float(rospy.get_param("~timeout", 45.0))
        rospy.wait_for_service(f"{NODE}/reset", timeout=30.0)
        cls.params = load_params(rospy.get_param(NODE))
        cls.frames = read_log(cls.log, cls.params.input.channel)
        cls.utimes = [u for u, _, _ in cls.frames]
        cls.t_of_utime = {}
        for u, dev, _ in cls.frames:
            cls.t_of_utime[u] = dev if math.isfinite(dev) else u * 1e-6
        # expected decisions: the same frames offline through EpisodeRunner with the node's parameters
        p, s = cls.params, cls.params.segmentation
        lib = BehaviourLibrary.load(p.model_folder)
        cls.unknown = [b for b in str(rospy.get_param("~unknown_behaviours", "")).replace(",", " ").split() if b]
        cls.expected, cls.expected_rejected = offline_episodes(
            [(cls.t_of_utime[u], m) for u, _, m in cls.frames],
            lib,
            make_recognizer,
            mode=p.mode,
            threshold=p.upsilon,
            rollout_rate_hz=p.rollout_rate_hz,
            rollout_horizon=p.rollout_horizon,
            speed_threshold=s.speed_threshold,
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
        cls.signals, cls.decisions = [], []
        subs = [
            rospy.Subscriber(
                f"{NODE}/signals", RecognitionSignals, cls._on_signals, queue_size=10000, tcp_nodelay=True
            ),
            rospy.Subscriber(f"{NODE}/decision", Decision, cls._on_decision, queue_size=1000, tcp_nodelay=True),
        ]
        deadline = time.monotonic() + 20.0
        while any(sb.get_num_connections() < 1 for sb in subs) and time.monotonic() < deadline:
            time.sleep(0.05)
        cls.input_arrivals = []  # arrival times (s) of the replayed frames, seen here as the node sees them
        cls.lcm_stop = threading.Event()
        cls.lcm_thread = threading.Thread(target=cls._listen_lcm, daemon=True)
        if cls.params.input.source == "ros":  # a bag played into the node's (remapped) input topic
            subs.append(
                rospy.Subscriber(
                    rospy.get_param("~input_topic", "/recorded/marker_frames"),
                    rospy.AnyMsg,
                    cls._on_input,
                    queue_size=10000,
                    tcp_nodelay=True,
                )
            )
        else:  # replay.launch gives the node a private URL; never listen on the shared default group
            if not cls.params.input.lcm_url:
                raise RuntimeError("the recognizer has no ~input/lcm_url: the replay must run on a private LCM URL")
            cls.lcm_thread.start()
        cls.ready = rospy.Service("~ready", Trigger, lambda _r: TriggerResponse(success=True, message="ready"))
        # wait for the replay: every frame answered, then quiet
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout and not rospy.is_shutdown():
            with cls.lock:
                n = len(cls.signals)
                last = cls.signals[-1][1] if cls.signals else None
            if n >= len(cls.frames) and last is not None and time.time() - last > 1.0:
                break
            if n and last is not None and time.time() - last > QUIET_S:
                break
            time.sleep(0.1)

    @classmethod
    def _listen_lcm(cls):
        lc = lcm.LCM(cls.params.input.lcm_url)  # a private URL, checked in setUpClass

        lc.subscribe(cls.params.input.channel, lambda _channel, _data: cls._on_input(None))
        while not cls.lcm_stop.is_set():
            lc.handle_timeout(100)

    @classmethod
    def _on_input(cls, _m):
        with cls.lock:
            cls.input_arrivals.append(time.time())

    @classmethod
    def tearDownClass(cls):
        cls.lcm_stop.set()
        if cls.lcm_thread.is_alive():
            cls.lcm_thread.join(timeout=2.0)

    @classmethod
    def _on_signals(cls, m):
        with cls.lock:
            cls.signals.append((m, time.time()))

    @classmethod
    def _on_decision(cls, m):
        with cls.lock:
            cls.decisions.append(m)

    @staticmethod
    def us(stamp):
        return stamp.to_nsec() // 1000

    def test_log_is_usable(self):
        self.assertGreater(len(self.frames), 300)
        self.assertEqual(len(self.sidecar["trials"]), len({tr["trial_id"] for tr in self.sidecar["trials"]}))
        ts = [self.t_of_utime[u] for u in self.utimes]
        self.assertTrue(all(b > a for a, b in zip(ts, ts[1:])), "log frames must be in strictly increasing time")

    def test_signals_for_every_frame(self):
        with self.lock:
            stamps = [self.us(m.header.stamp) for m, _ in self.signals]
        self.assertEqual(len(stamps), len(self.frames), "one ~signals message per replayed frame")
        self.assertEqual(stamps, self.utimes, "signals carry their frame's driver time, in order")

    def test_signals_at_input_rate(self):
        with self.lock:
            recv = [t for _, t in self.signals]
            sent = list(self.input_arrivals)
        self.assertGreater(len(recv), 100)
        # against the input as it arrived (the player slows down with the machine, the node must keep up with it)
        self.assertGreater(len(sent), 100)
        rate = (len(recv) - 1) / (recv[-1] - recv[0])
        input_rate = (len(sent) - 1) / (sent[-1] - sent[0])
        self.assertLess(
            abs(rate - input_rate) / input_rate,
            RATE_TOLERANCE,
            f"signals at {rate:.1f} Hz, input at {input_rate:.1f} Hz",
        )

    def test_signal_states(self):
        with self.lock:
            msgs = [m for m, _ in self.signals]
        states = {m.state for m in msgs}
        self.assertTrue({RecognitionSignals.IDLE, RecognitionSignals.OBSERVING, RecognitionSignals.DECIDED} <= states)
        for m in msgs:
            if m.state == RecognitionSignals.IDLE:
                self.assertEqual(len(m.signals), 0)
            else:
                self.assertEqual(len(m.signals), len(m.behaviours))
                self.assertEqual(len(m.signals), len(m.objects))
                self.assertAlmostEqual(sum(m.signals), 1.0, places=6)
                self.assertGreaterEqual(m.elapsed, 0.0)

    def test_decisions_match_offline_episode_runner(self):
        with self.lock:
            got = [
                (d.episode, self.t_of_utime.get(self.us(d.header.stamp)), d.behaviour, d.object) for d in self.decisions
            ]
        self.assertGreater(len(self.expected), 0)
        self.assertEqual(got, self.expected)
        episodes = [d[0] for d in got]
        self.assertEqual(len(episodes), len(set(episodes)), "one decision per episode")
        with self.lock:
            for d in self.decisions:
                self.assertEqual(d.threshold, self.params.upsilon)
                self.assertGreater(d.ratio, d.threshold)
                self.assertGreater(d.latency, 0.0)
                self.assertEqual(d.mode, self.params.mode)

    def test_decisions_match_trial_labels(self):
        with self.lock:
            got = [(self.t_of_utime.get(self.us(d.header.stamp)), d.behaviour, d.object) for d in self.decisions]
        right = 0
        known = [tr for tr in self.sidecar["trials"] if tr["behaviour"] not in self.unknown]
        for tr in known:
            lo, hi = tr["device_time_start"], tr["device_time_end"]
            label = (tr["behaviour"], tr["object"])
            offline = [(b, o) for _, t, b, o in self.expected if lo <= t <= hi]
            node = [(b, o) for t, b, o in got if t is not None and lo <= t <= hi]
            self.assertLessEqual(len(node), 1, f"trial {tr['trial_id']}: more than one decision {node}")
            if offline == [label]:
                right += 1
                self.assertEqual(node, [label], f"trial {tr['trial_id']}")
        self.assertGreaterEqual(
            right,
            MIN_OFFLINE_CORRECT * len(known),
            f"the mode gets only {right} of {len(known)} known trials right offline",
        )

    def rejected_episodes(self) -> dict:
        """Episode -> device time of its first REJECTED signals message."""
        out = {}
        with self.lock:
            for m, _ in self.signals:
                if m.state == RecognitionSignals.REJECTED and m.episode not in out:
                    out[m.episode] = self.t_of_utime.get(self.us(m.header.stamp))
        return out

    def test_rejections_match_offline_episode_runner(self):
        self.assertEqual(sorted(self.rejected_episodes()), sorted(set(self.expected_rejected)))

    def test_unknown_behaviours_are_rejected_or_decided_late(self):
        rejected = self.rejected_episodes()
        with self.lock:
            decided = [(d.episode, self.t_of_utime.get(self.us(d.header.stamp))) for d in self.decisions]
        trials = self.sidecar["trials"]
        for k, tr in enumerate(trials):
            # the trial's window runs to the next trial's start: the rest check fires after the motion's rest
            lo, hi = tr["device_time_start"], trials[k + 1]["device_time_start"] if k + 1 < len(trials) else math.inf
            a, b = tr["motion_start_device_time"], tr["motion_end_device_time"]
            eps = {e for e, t in list(rejected.items()) + decided if t is not None and lo <= t <= hi}
            rej = [e for e in eps if e in rejected]
            if tr["behaviour"] in self.unknown:
                early = [
                    t
                    for e, t in decided
                    if e in eps and e not in rejected and t is not None and (t - a) / (b - a) <= 0.5
                ]
                self.assertTrue(
                    rej or not early,
                    f"unknown trial {tr['trial_id']}: decided at {early} (<= 50 % of its motion) and never rejected",
                )
            else:
                self.assertEqual(rej, [], f"known trial {tr['trial_id']} was rejected (episodes {rej})")
        if self.unknown:
            n = sum(tr["behaviour"] in self.unknown for tr in self.sidecar["trials"])
            self.assertGreater(n, 0, f"the log has no trial of {self.unknown}")


if __name__ == "__main__":
    rostest.rosrun("dmp_recognition", "recognizer_replay_check", RecognizerReplayCheck)
