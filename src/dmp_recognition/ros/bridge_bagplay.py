"""``rosbag play`` for launch files, started once the consumers are up (launch/replay_bag.launch).

Waits until the ROS master knows every ``--wait-for`` service (e.g. ``/recognizer/reset``: the recognizer's
subscriber exists), then execs ``rosbag play`` with the bag, ``--rate`` and the topic remappings. Remappings are
given as ``--remap FROM=TO`` (``bridge_run.py`` strips ROS-style ``FROM:=TO`` arguments)::

    <node pkg="dmp_recognition" type="bridge_run.py" name="bag_replay"
          args="dmp_recognition.ros.bridge_bagplay BAG --speed 3 --wait-for /recognizer/reset
                --remap /recognizer/marker_frames=/recorded/marker_frames"/>
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys

EXIT_USAGE = 2


def play_command(bag: str, speed: float, remaps: list, quiet: bool = True) -> list:
    """The ``rosbag play`` command line (``FROM=TO`` remappings become ``FROM:=TO``)."""
    cmd = ["rosbag", "play", "--rate", f"{speed:g}"] + (["--quiet"] if quiet else []) + [bag]
    for r in remaps:
        src, sep, dst = r.partition("=")
        if not sep or not src or not dst:
            raise ValueError(f"--remap {r!r}: expected FROM=TO")
        cmd.append(f"{src}:={dst}")
    return cmd


def main(argv: list | None = None) -> int:
    """Entry point: ``BAG [--speed S] [--wait-for SERVICE]... [--remap FROM=TO]...``; execs rosbag play."""
    p = argparse.ArgumentParser(prog="bridge_bagplay", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="rosbag to play")
    p.add_argument("--speed", type=float, default=1.0, help="playback rate factor (rosbag play --rate)")
    p.add_argument("--wait-for", action="append", default=[], help="ROS service to wait for first (repeatable)")
    p.add_argument("--wait-timeout", type=float, default=60.0, help="seconds to wait for those services")
    p.add_argument("--remap", action="append", default=[], help="topic remapping FROM=TO (repeatable)")
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    if not os.path.isfile(a.bag):
        print(f"bridge_bagplay: error: no such bag {a.bag}", file=sys.stderr)
        return EXIT_USAGE
    if not a.speed > 0:
        print(f"bridge_bagplay: error: --speed must be > 0, got {a.speed}", file=sys.stderr)
        return EXIT_USAGE
    try:
        cmd = play_command(a.bag, a.speed, a.remap)
    except ValueError as exc:
        print(f"bridge_bagplay: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if shutil.which(cmd[0]) is None:
        print("bridge_bagplay: error: rosbag not found (install python3-rosbag / ros-<distro>-rosbag)", file=sys.stderr)
        return EXIT_USAGE
    if a.wait_for:
        from dmp_recognition.ros.bridge_demo import wait_for_services_xmlrpc

        try:
            wait_for_services_xmlrpc(a.wait_for, a.wait_timeout)
        except TimeoutError as exc:
            print(f"bridge_bagplay: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    sys.stdout.flush()
    os.execvp(cmd[0], cmd)
    return 127  # not reached
