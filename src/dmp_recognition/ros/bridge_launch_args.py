"""Refuse launch-argument typos: roslaunch ignores ``name:=value`` arguments that the launch file does not declare.

roslaunch 1.15 silently drops an undeclared top-level argument (``roslaunch dmp_recognition demo.launch
upsilom:=2.5`` runs with the default Upsilon). This node, started by each of the package's launch files, reads
the command line of the roslaunch process that started it (its parent), and when that command launches the file
given with ``--launch-file``, compares its ``name:=value`` arguments with the file's top-level ``<arg>``
declarations. An unknown name prints one line (with the closest declared names) and stops the launch (SIGINT to
roslaunch, as Ctrl-C). Under rostest, another launch file including this one, or on a remote machine, the
command line is not that file's: nothing is checked.
"""

from __future__ import annotations

import argparse
import difflib
import os
import signal
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def declared_args(launch_file: str) -> set:
    """Names of the top-level ``<arg>`` elements of a launch file."""
    root = ET.parse(launch_file).getroot()
    return {el.get("name") for el in root.findall("arg") if el.get("name")}


def command_args(cmdline: list, launch_file: str) -> list | None:
    """The ``name:=value`` names of a roslaunch command line that launches ``launch_file``; None when the
    command does not launch it (another file, rostest, not roslaunch)."""
    if not cmdline or not any(Path(a).name == "roslaunch" for a in cmdline[:2]):
        return None
    base = Path(launch_file).name
    if not any(Path(a).name == base for a in cmdline if ":=" not in a):
        return None
    return [a.split(":=", 1)[0] for a in cmdline if ":=" in a and not a.startswith("_")]


def unknown_args(cmdline: list, launch_file: str) -> list:
    """``(name, suggestions)`` for every undeclared argument of the command line."""
    names = command_args(cmdline, launch_file)
    if not names:
        return []
    known = declared_args(launch_file)
    return [(n, difflib.get_close_matches(n, sorted(known), n=3)) for n in names if n not in known]


def parent_cmdline(pid: int | None = None) -> list:
    """Command line of the parent process (``/proc``); [] when unreadable."""
    try:
        raw = Path(f"/proc/{pid or os.getppid()}/cmdline").read_bytes()
    except OSError:
        return []
    return [a.decode(errors="replace") for a in raw.split(b"\0") if a]


def main(argv: list | None = None) -> int:
    """Entry point: ``--launch-file FILE``; returns 0 when every argument is declared, else stops roslaunch."""
    p = argparse.ArgumentParser(prog="bridge_launch_args", description=__doc__.split("\n\n")[0])
    p.add_argument("--launch-file", required=True, help="the launch file this node belongs to")
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    bad = unknown_args(parent_cmdline(), a.launch_file)
    if not bad:
        return 0
    name = Path(a.launch_file).name
    parts = [f"{n}" + (f" (did you mean {' or '.join(s)}?)" if s else "") for n, s in bad]
    print(
        f"{name}: error: unknown launch argument(s): {', '.join(parts)}; declared: "
        f"{', '.join(sorted(declared_args(a.launch_file)))}",
        file=sys.stderr,
        flush=True,
    )
    os.kill(os.getppid(), signal.SIGINT)
    return 2
