#!/usr/bin/env python3
"""Run a dmp_recognition command line (a module with ``main(argv) -> int``) as a roslaunch node.

roslaunch appends ``__name:=...`` and ``__log:=...`` to every node's command line, which the plain argparse
command lines of the driver and the simulator reject. This runner removes ROS arguments (``rospy.myargv``) and
calls ``MODULE.main(args)`` in-process, so the module's own signal handling (SIGINT from roslaunch) applies::

    <node pkg="dmp_recognition" type="bridge_run.py" name="vz4000_driver"
          args="dmp_recognition.mocap.driver --source udp://0.0.0.0:9090 --lcm-url ..."/>

Only modules under ``dmp_recognition.`` are accepted.
"""

from __future__ import annotations

import os
import sys

if sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
    sys.path.pop(0)  # run as a script: do not shadow top-level modules with this folder's files

PACKAGE_PREFIX = "dmp_recognition."
EXIT_USAGE = 2


def strip_ros_args(argv: list) -> list:
    """``argv`` without ROS remapping / special arguments (``name:=value``, ``__name:=...``)."""
    return [a for a in argv if ":=" not in a]


def main(argv: list | None = None) -> int:
    """Entry point: ``bridge_run.py MODULE [ARGS...]``; returns the module's exit code."""
    import importlib

    args = strip_ros_args(list(sys.argv[1:] if argv is None else argv))
    if not args or args[0] in ("-h", "--help"):
        print(
            "usage: bridge_run.py MODULE [ARGS...]  (MODULE: dmp_recognition.<...> with main(argv))\n"
            "Runs MODULE.main(ARGS) with ROS arguments (name:=value) removed, for roslaunch.",
            file=sys.stderr,
        )
        return 0 if args else EXIT_USAGE
    name, rest = args[0], args[1:]
    if not name.startswith(PACKAGE_PREFIX):
        print(f"bridge_run.py: refusing module {name!r}: only {PACKAGE_PREFIX}* command lines", file=sys.stderr)
        return EXIT_USAGE
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        print(f"bridge_run.py: cannot import {name}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    entry = getattr(module, "main", None)
    if not callable(entry):
        print(f"bridge_run.py: {name} has no main(argv)", file=sys.stderr)
        return EXIT_USAGE
    code = entry(rest)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
