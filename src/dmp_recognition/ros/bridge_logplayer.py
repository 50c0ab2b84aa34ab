"""Replay an LCM log into the recognizer with the lcm wheel's ``lcm-logplayer`` (launch/replay.launch).

Waits until the given ROS services exist (by default the recognizer's ``/recognizer/reset``: the recognizer has
subscribed to LCM), then runs the real ``lcm-logplayer`` binary (``lcm.LCM_BIN_DIR``; the venv's
``lcm-logplayer`` is a Python wrapper that would survive a kill) in its own process group, and stops it on
SIGINT / SIGTERM / SIGHUP. Refuses LCM's default URL: a replay must not reach other programs on the default group.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

DEFAULT_LCM_URLS = (
    "",
    "udpm://239.255.76.67:7667",
    "udpm://239.255.76.67:7667?ttl=0",
    "udpm://239.255.76.67:7667?ttl=1",
)
EXIT_USAGE = 2
STOP_GRACE_S = 2.0


class ReplayError(RuntimeError):
    """The replay cannot start (no log, default LCM URL, no lcm-logplayer, services not up)."""


def logplayer_binary() -> str:
    """Path of the lcm wheel's native ``lcm-logplayer``."""
    import lcm

    path = os.path.join(lcm.LCM_BIN_DIR, "lcm-logplayer")
    if not os.path.isfile(path):
        raise ReplayError(f"lcm-logplayer not found at {path} (pip package lcm)")
    return os.path.realpath(path)


def player_command(log: str, lcm_url: str, speed: float = 1.0, channels: str | None = None) -> list:
    """Command line of the native ``lcm-logplayer``.

    Parameters
    ----------
    log : str
        LCM log file.
    lcm_url : str
        Where to publish; LCM's default URL is refused.
    speed : float, optional (default: 1)
        Playback speed factor (> 0).
    channels : str, optional
        GLib regular expression of the channels to play (default: all).
    """
    if lcm_url.strip() in DEFAULT_LCM_URLS or lcm_url.strip().startswith("udpm://239.255.76.67:7667"):
        raise ReplayError(
            f"refusing LCM URL {lcm_url!r}: replay on a private URL such as "
            f"udpm://239.255.76.67:<port>?ttl=0 (other programs use LCM's default group)"
        )
    if not os.path.isfile(log):
        raise ReplayError(f"no LCM log at {log}")
    if not speed > 0:
        raise ReplayError(f"speed must be > 0, got {speed}")
    cmd = [logplayer_binary(), f"--speed={speed:g}", f"--lcm-url={lcm_url}"]
    if channels:
        cmd.append(f"--regexp={channels}")
    return cmd + [log]


def wait_for_services(names: list, timeout_s: float) -> None:
    """Wait until every ROS service in ``names`` is advertised (raises :class:`ReplayError` on timeout)."""
    if not names:
        return
    import rospy

    deadline = time.monotonic() + timeout_s
    for name in names:
        left = deadline - time.monotonic()
        try:
            rospy.wait_for_service(name, timeout=max(left, 0.01))
        except rospy.ROSException:
            raise ReplayError(f"service {name} did not appear within {timeout_s:g} s") from None


def build_parser() -> argparse.ArgumentParser:
    """Command line of the replay (``bridge_run.py dmp_recognition.ros.bridge_logplayer ...``)."""
    p = argparse.ArgumentParser(
        prog="bridge_logplayer", description="Replay an LCM log with lcm-logplayer once the recognizer is up."
    )
    p.add_argument("log", help="LCM log file (lcm-logger output)")
    p.add_argument("--lcm-url", required=True, help="private LCM URL, e.g. udpm://239.255.76.67:7711?ttl=0")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--channels", default=None, help="regular expression of the channels to play (default: all)")
    p.add_argument(
        "--wait-for",
        action="append",
        default=None,
        help="ROS service to wait for before playing (repeatable; default /recognizer/reset; 'none' to start at once)",
    )
    p.add_argument("--wait-timeout", type=float, default=60.0, help="seconds to wait for the services")
    p.add_argument("--delay", type=float, default=0.0, help="seconds to wait after the services appeared")
    return p


def main(argv: list | None = None) -> int:
    """Entry point; returns the player's exit code (2: cannot start)."""
    args = build_parser().parse_args(argv)
    services = [s for s in (args.wait_for or ["/recognizer/reset"]) if s and s.lower() != "none"]
    stop = threading.Event()
    proc: list = []

    def _on_signal(signum, _frame):
        stop.set()
        if proc and proc[0].poll() is None:
            os.killpg(proc[0].pid, signal.SIGTERM)

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    try:
        cmd = player_command(os.path.abspath(args.log), args.lcm_url, args.speed, args.channels)
        wait_for_services(services, args.wait_timeout)
    except ReplayError as exc:
        print(f"bridge_logplayer: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    if stop.wait(args.delay):
        return 0
    print(f"[replay] {' '.join(cmd[1:])}", flush=True)
    proc.append(subprocess.Popen(cmd, start_new_session=True))
    try:
        rc = proc[0].wait()
    finally:
        if proc[0].poll() is None:
            os.killpg(proc[0].pid, signal.SIGTERM)
            try:
                proc[0].wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                os.killpg(proc[0].pid, signal.SIGKILL)
    print(f"[replay] done ({args.log}, exit {rc})", flush=True)
    return 0 if stop.is_set() else int(rc)
