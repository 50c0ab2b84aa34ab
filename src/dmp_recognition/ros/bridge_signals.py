"""Per-hypothesis signal topics for rqt_plot: ``~signals`` (RecognitionSignals) -> ``<out>/<behaviour>_<object>``.

rqt_plot addresses array elements by index only (``/recognizer/signals/signals[3]``), and which hypothesis an
index is depends on the model. This node republishes each hypothesis' recognition signal rs_k (paper eq. 7, in
[0, 1]) as ``std_msgs/Float64`` on its own topic named after the behaviour and the object, so that::

    rqt_plot /recognizer/signal/R_LO/data /recognizer/signal/L_RO/data

shows named curves. Idle frames (no hypotheses) publish nothing. Topics are advertised on first use.
Run by launch/demo.launch and the other launch files with ``signal_topics:=true``.
"""

from __future__ import annotations

import argparse
import re
import sys

SAFE = re.compile(r"[^A-Za-z0-9_]")


def topic_name(prefix: str, behaviour: str, obj: str) -> str:
    """``prefix/<behaviour>_<object>`` with characters illegal in ROS names replaced by ``_``."""
    name = SAFE.sub("_", f"{behaviour}_{obj}")
    if not name or not name[0].isalpha():
        name = "h_" + name
    return f"{prefix.rstrip('/')}/{name}"


class SignalSplitter:
    """Republishes RecognitionSignals as one Float64 topic per hypothesis.

    Parameters
    ----------
    prefix : str
        Topic prefix (e.g. ``/recognizer/signal``).
    publisher : callable
        ``publisher(topic) -> object with publish(value: float)``; rospy in the node, a fake in tests.
    """

    def __init__(self, prefix: str, publisher) -> None:
        self.prefix = prefix
        self.publisher = publisher
        self.pubs: dict = {}

    def on_signals(self, msg) -> int:
        """Publish the signals of ``msg``; returns how many were published."""
        n = min(len(msg.behaviours), len(msg.objects), len(msg.signals))
        for b, o, s in zip(msg.behaviours[:n], msg.objects[:n], msg.signals[:n]):
            topic = topic_name(self.prefix, b, o)
            pub = self.pubs.get(topic)
            if pub is None:
                pub = self.pubs[topic] = self.publisher(topic)
            pub.publish(float(s))
        return n


def main(argv: list | None = None) -> int:
    """Entry point: ``[--input TOPIC] [--prefix PREFIX]``; runs until shutdown."""
    p = argparse.ArgumentParser(prog="bridge_signals", description=__doc__.split("\n\n")[0])
    p.add_argument("--input", default="/recognizer/signals", help="RecognitionSignals topic")
    p.add_argument("--prefix", default="/recognizer/signal", help="prefix of the per-hypothesis topics")
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    import rospy
    from std_msgs.msg import Float64

    from dmp_recognition.msg import RecognitionSignals

    rospy.init_node("signal_topics", anonymous=False)
    splitter = SignalSplitter(a.prefix, lambda t: rospy.Publisher(t, Float64, queue_size=10))
    rospy.Subscriber(a.input, RecognitionSignals, splitter.on_signals, queue_size=100)
    rospy.spin()
    return 0
