#!/usr/bin/env python3
"""Convert an LCM log of the VZ4000 driver into a rosbag of ``dmp_recognition/MarkerFrame``.

Each ``marker_frame_t`` on the frames channel becomes the message the recognizer node publishes on
``~marker_frames`` with ``output/stamp_source: host`` (header stamp = the driver's host receive time, frame id =
the frame's world frame, positions in metres, visibility and status), on ``--topic`` (default
``/recognizer/marker_frames``, the topic a ``rosbag record`` of a recognizer session holds), recorded at the
driver's host time. Playing the bag into a recognizer with ``input/source: ros`` (launch/replay_bag.launch) gives
the decisions of the same log replayed over LCM (launch/replay.launch).

The shipped test bag is made from the shipped log::

    source tools/env.sh && python tools/lcm_log_to_bag.py test/data/vz4000_reaching.lcmlog \\
        test/data/vz4000_reaching.bag
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_TOPIC = "/recognizer/marker_frames"
DEFAULT_CHANNEL = "VZ4000_FRAMES"


def convert(log_path: Path, bag_path: Path, topic: str = DEFAULT_TOPIC, channel: str = DEFAULT_CHANNEL) -> int:
    """Write the bag; returns the number of frames written. Raises ValueError when the log has none."""
    import lcm
    import rosbag
    import rospy

    from dmp_recognition.mocap.lcm_io import decode_marker_frame
    from dmp_recognition.ros.marker_input import frame_to_msg

    if not log_path.is_file():
        raise ValueError(f"{log_path}: no such LCM log")
    n = 0
    tmp = bag_path.with_name(bag_path.name + ".part")
    log = lcm.EventLog(str(log_path), "r")
    try:
        with rosbag.Bag(str(tmp), "w") as bag:
            for ev in log:
                if ev.channel != channel:
                    continue
                frame = decode_marker_frame(ev.data)
                msg = frame_to_msg(frame)
                us = int(frame.utime) if frame.utime > 0 else int(ev.timestamp)
                bag.write(topic, msg, t=rospy.Time(us // 1_000_000, (us % 1_000_000) * 1000))
                n += 1
    finally:
        log.close()
    if n == 0:
        tmp.unlink(missing_ok=True)
        raise ValueError(f"{log_path}: no {channel} messages")
    tmp.replace(bag_path)
    return n


def main(argv: list | None = None) -> int:
    """Entry point; returns 0, or 2 with a one-line error."""
    p = argparse.ArgumentParser(prog="lcm_log_to_bag", description=__doc__.split("\n\n")[0])
    p.add_argument("log", type=Path, help="LCM log (lcm-logger output)")
    p.add_argument("bag", type=Path, help="rosbag to write")
    p.add_argument("--topic", default=DEFAULT_TOPIC, help=f"bag topic (default {DEFAULT_TOPIC})")
    p.add_argument("--channel", default=DEFAULT_CHANNEL, help=f"LCM frames channel (default {DEFAULT_CHANNEL})")
    a = p.parse_args(argv)
    try:
        n = convert(a.log, a.bag, a.topic, a.channel)
    except (OSError, ValueError) as exc:
        print(f"lcm_log_to_bag: error: {exc}", file=sys.stderr)
        return 2
    print(f"{a.bag}: {n} frames on {a.topic}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
