"""Command line of ``scripts/operator_console``: configuration, client, state, dispatcher, app."""

from __future__ import annotations

import argparse
import io
import os
import sys
import time

from dmp_recognition import schema
from dmp_recognition.console.config import ConsoleConfig, default_config_path, load_config
from dmp_recognition.console.state import ConsoleState

EXIT_USAGE = 2
EXIT_STACK_DOWN = 1
STATUS_LOG_LINES = 15


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``operator_console``."""
    p = argparse.ArgumentParser(
        prog="operator_console",
        description="Terminal operator console of the dmp_recognition stack (works over SSH, no display needed): "
        "live mocap / recognition / robot panels and an event log; keys and a command line to arm, "
        "e-stop, reset, change Upsilon, load a model, record demonstrations from the VZ4000 LCM "
        "stream and retrain the behaviour library. Press ? in the console for the commands. "
        "Configuration: config/console.yaml.",
    )
    p.add_argument("--config", default=None, help=f"console configuration (default: {default_config_path()})")
    p.add_argument("--master-uri", default=None, help="ROS master URI (default: $ROS_MASTER_URI)")
    p.add_argument("--recognizer", default=None, help="recognizer node name (default from config: /recognizer)")
    p.add_argument("--controller", default=None, help="iCub controller node name (default: /icub_controller)")
    p.add_argument("--folder", default=None, help="trial folder for recordings and training")
    p.add_argument("--models", default=None, help="folder for retrained models")
    p.add_argument(
        "--lcm-url",
        default=None,
        help="LCM URL the recorder listens to (default: the running recognizer's ~input/lcm_url, else "
        "config/vz4000.yaml)",
    )
    p.add_argument(
        "--channel",
        default=None,
        help="LCM channel of the marker frames (default: the recognizer's, else VZ4000_FRAMES)",
    )
    p.add_argument("--refresh", type=float, default=None, help="panel refresh rate, Hz (default: 30)")
    p.add_argument(
        "--fake",
        action="store_true",
        help="no ROS: a simulated stack feeds the panels (try the keys, check the terminal)",
    )
    p.add_argument(
        "--status",
        type=float,
        default=None,
        metavar="SECONDS",
        help="no UI: connect, wait SECONDS, print the panels as text and exit (1 when the master or a node is down)",
    )
    return p


def config_from_args(args) -> ConsoleConfig:
    """Configuration file plus command-line overrides."""
    ov: dict = {}

    def put(section: str, key: str, value) -> None:
        if value is not None:
            ov.setdefault(section, {})[key] = value

    put("ros", "recognizer_node", args.recognizer)
    put("ros", "controller_node", args.controller)
    put("recording", "folder", args.folder)
    put("recording", "lcm_url", args.lcm_url)
    put("recording", "channel", args.channel)
    put("training", "models_folder", args.models)
    put("display", "refresh_rate", args.refresh)
    return load_config(args.config, ov)


def build(cfg: ConsoleConfig, client=None, **dispatcher_kw) -> tuple:
    """``(state, client, dispatcher)`` for ``cfg`` (client default: :class:`RosClient`)."""
    from dmp_recognition.console.commands import Dispatcher

    d = cfg.display
    state = ConsoleState(
        cfg.ros.recognizer_node,
        cfg.ros.controller_node,
        rate_window=d.rate_window,
        stale_after=d.stale_after,
        rest_duration=cfg.episodes.rest_duration,
        max_episode_duration=cfg.episodes.max_episode_duration,
        log_lines=d.log_lines,
        expected_rate=d.expected_rate,
        diagnostics_timeout=d.diagnostics_timeout,
    )
    if client is None:
        from dmp_recognition.console.ros_client import RosClient

        client = RosClient(cfg.ros)
    return state, client, Dispatcher(client, state, cfg, **dispatcher_kw)


def build_app(cfg: ConsoleConfig, client=None, **dispatcher_kw):
    """The textual app for ``cfg`` (client default: :class:`RosClient`)."""
    from dmp_recognition.console.app import ConsoleApp

    state, client, dispatcher = build(cfg, client, **dispatcher_kw)
    return ConsoleApp(
        client,
        state,
        dispatcher,
        refresh_rate=cfg.display.refresh_rate,
        max_joints=cfg.display.max_joints,
        panel_rate=cfg.display.panel_rate,
    )


def status_report(cfg: ConsoleConfig, seconds: float, client=None) -> tuple:
    """Connect for ``seconds``, then ``(exit code, text)`` of every panel and the last log lines."""
    from dmp_recognition.console.render import render_log_entry, render_plain

    state, client, dispatcher = build(cfg, client)
    out, sys.stdout = sys.stdout, io.StringIO()  # rospy prints "Unable to register ..." while the master is down
    try:
        client.start(state)
        time.sleep(seconds)
        snap = state.snapshot()
    finally:
        dispatcher.shutdown()
        client.stop()
        sys.stdout = out
    lines = [render_plain(snap)]
    lines += [render_log_entry(e).plain for e in state.entries_since(0)[-STATUS_LOG_LINES:]]
    up = snap.link.master == "up" and all(n.state == "up" for n in snap.link.nodes.values())
    return (0 if up else EXIT_STACK_DOWN), "\n".join(lines)


def main(argv: list | None = None) -> int:
    """Entry point of ``scripts/operator_console``; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args([a for a in argv if ":=" not in a])  # ROS remappings are not ours
    try:
        with schema.exit_on_config_error("operator_console"):  # "operator_console: error: key: reason"
            cfg = config_from_args(args)
    except SystemExit as exc:
        return int(exc.code or EXIT_USAGE)
    if args.master_uri:
        os.environ["ROS_MASTER_URI"] = args.master_uri
    client = None
    if args.fake:
        from dmp_recognition.testing.console_fake import FakeStackClient

        client = FakeStackClient(simulate=True)
    if args.status is not None:
        code, text = status_report(cfg, max(args.status, 0.0), client)
        try:
            print(text, flush=True)
        except BrokenPipeError:  # e.g. piped into head
            sys.stdout = None
        return code
    app = build_app(cfg, client)
    app.run()
    return 0
