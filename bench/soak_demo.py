#!/usr/bin/env python3
"""Soak: the demo stack (simulator, driver, recognizer, mock iCub) running for a long time at a raised speed.

Starts its own ROS master on a free port and ``demo.launch`` with the simulator looping over the held-out trials,
counts every decision and every reaction event, and prints each node's resident memory (MB) and CPU use (% of
one core) after the warm-up and at the end, with the growth. Every decision must be accounted for by a reaction
event of the same episode (started, refused, preempted or aborted). Exit code 1 when a node died, a decision has
no reaction event, or nothing was decided.

    python bench/soak_demo.py --minutes 30 --speed 4      # what ``make soak`` runs
    python bench/soak_demo.py --minutes 2                 # a quick look
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from dmp_recognition.local_ports import free_port

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 1e6


@dataclass
class Tally:
    """Decisions and reaction events seen on the topics, by recognizer episode."""

    decisions: dict = field(default_factory=dict)  # episode -> "B(O)"
    reactions: dict = field(default_factory=dict)  # episode -> set of event kinds
    signals: int = 0

    def unaccounted(self) -> list:
        """Episodes decided but with no reaction event at all (every decision must reach the controller)."""
        return sorted(e for e in self.decisions if e not in self.reactions)


def descendants(root: int) -> list:
    """Every process below ``root`` (pids), from /proc."""
    children: dict = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        for c in children.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def node_name(pid: int) -> str | None:
    """The ROS node name of a process (its ``__name:=`` argument), or None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    for a in argv:
        if a.startswith(b"__name:="):
            return a.split(b"=", 1)[1].decode()
    return None


def sample(pid: int) -> tuple[float, float] | None:
    """(CPU seconds used so far, resident memory in MB) of one process."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        statm = Path(f"/proc/{pid}/statm").read_text().split()
    except OSError:
        return None
    cpu = (int(fields[11]) + int(fields[12])) / CLK_TCK
    return cpu, int(statm[1]) * PAGE_MB


def snapshot(root: int) -> dict:
    """node name -> (pid, cpu seconds, RSS MB, wall time) for every ROS node below ``root``."""
    out = {}
    for pid in descendants(root):
        name = node_name(pid)
        s = sample(pid) if name else None
        if s:
            out[name] = (pid, s[0], s[1], time.monotonic())
    return out


def report(a: dict, b: dict) -> None:
    """Per-node RSS at both samples, its growth, and the CPU share in between."""
    print(f"{'node':24s} {'RSS start MB':>12s} {'RSS end MB':>11s} {'growth MB':>10s} {'CPU % (1 core)':>15s}")
    for name in sorted(a):
        if name not in b:
            print(f"{name:24s} {a[name][2]:12.1f} {'(gone)':>11s}")
            continue
        _, c0, r0, t0 = a[name]
        _, c1, r1, t1 = b[name]
        print(f"{name:24s} {r0:12.1f} {r1:11.1f} {r1 - r0:10.1f} {100 * (c1 - c0) / max(t1 - t0, 1e-9):15.1f}")


def main(argv=None) -> int:
    """Run the soak; see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="duration after the warm-up (default: 30)")
    ap.add_argument("--warmup", type=float, default=60.0, help="seconds before the first sample (default: 60)")
    ap.add_argument("--speed", type=float, default=4.0, help="simulator playback speed (default: 4)")
    ap.add_argument("--rest", type=float, default=1.0, help="rest between trials, s (default: 1)")
    args = ap.parse_args(argv)

    import rospy
    from dmp_recognition.msg import Decision, ReactionEvent, RecognitionSignals

    port = free_port()
    env = dict(
        os.environ,
        ROS_MASTER_URI=f"http://127.0.0.1:{port}",
        ROS_IP="127.0.0.1",
        ROS_HOME=tempfile.mkdtemp(prefix="soak_ros_"),
    )
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
    lcm_url = f"udpm://239.255.76.67:{random.randint(20000, 50000)}?ttl=0"
    log = open(Path(env["ROS_HOME"]) / "soak_roslaunch.log", "w")
    core = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    launch = None
    tally = Tally()
    try:
        time.sleep(3.0)
        launch = subprocess.Popen(
            [
                "roslaunch",
                "--wait",
                "dmp_recognition",
                "demo.launch",
                "loop:=true",
                "limit:=120",
                f"speed:={args.speed}",
                f"rest:={args.rest}",
                f"lcm_url:={lcm_url}",
            ],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        rospy.init_node("soak_monitor", anonymous=True, disable_signals=True)

        def on_decision(m):
            tally.decisions[m.episode] = f"{m.behaviour}({m.object})"

        def on_event(m):
            if m.episode:
                tally.reactions.setdefault(m.episode, set()).add(m.kind)

        def on_signals(_m):
            tally.signals += 1

        rospy.Subscriber("/recognizer/decision", Decision, on_decision, queue_size=100)
        rospy.Subscriber("/icub_controller/events", ReactionEvent, on_event, queue_size=1000)
        rospy.Subscriber("/recognizer/signals", RecognitionSignals, on_signals, queue_size=1000)
        print(
            f"soak: master {env['ROS_MASTER_URI']}, LCM {lcm_url}, speed {args.speed}, "
            f"{args.minutes:g} min after a {args.warmup:g} s warm-up; roslaunch log {log.name}",
            flush=True,
        )
        time.sleep(args.warmup)
        first = snapshot(launch.pid)
        if not first:
            print("error: no node is running (see the roslaunch log)")
            return 1
        t_end = time.monotonic() + 60.0 * args.minutes
        next_line = time.monotonic() + 60.0
        while time.monotonic() < t_end:
            if launch.poll() is not None:
                print(f"error: roslaunch exited with code {launch.returncode}")
                return 1
            time.sleep(1.0)
            if time.monotonic() >= next_line:
                next_line += 60.0
                print(
                    f"  {len(tally.decisions)} decisions, {len(tally.reactions)} episodes with reaction events, "
                    f"{tally.signals} signal messages",
                    flush=True,
                )
        last = snapshot(launch.pid)
        time.sleep(2.0)  # reaction events of the last decisions
        report(first, last)
        missing = tally.unaccounted()
        died = sorted(set(first) - set(last))
        print(
            f"decisions: {len(tally.decisions)}; with a reaction event: {len(tally.decisions) - len(missing)}; "
            f"unaccounted: {len(missing)}{' ' + str(missing[:10]) if missing else ''}; nodes gone: {died or 'none'}"
        )
        return 0 if tally.decisions and not missing and not died else 1
    finally:
        for p in (launch, core):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
        log.close()


if __name__ == "__main__":
    sys.exit(main())
