"""Loading config/icub*.yaml and config/reactions.yaml and building backend + controller from them.

The same mapping comes either from YAML files (tests, benchmarks, CLI) or from the ROS parameter server (the node
loads the YAML into its private namespace). It is validated against the schema of
:mod:`dmp_recognition.robot.config_schema` (types, ranges and defaults of every key, unknown keys rejected); every
error is one :class:`~dmp_recognition.robot.errors.RobotConfigError` line naming the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dmp_recognition import schema
from dmp_recognition.paths import config_dir
from dmp_recognition.robot.backend import CommandLog
from dmp_recognition.robot.clock import Clock, WallClock
from dmp_recognition.robot.config_schema import (
    ReactionsConfig,
    RobotConfig,
    validate_reactions,
    validate_robot,
)
from dmp_recognition.robot.controller import ControllerParams, RobotController
from dmp_recognition.robot.errors import RobotConfigError
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, PART_JOINTS, PartSpec
from dmp_recognition.robot.reactions import ReactionLibrary
from dmp_recognition.robot.transform import RootTransform

BACKENDS = ("mock", "yarp", "ros")
_REACTIONS = "_reactions"


def config_path(name: str) -> Path:
    """Path of a file in the package's config/ folder (source tree, devel or install space)."""
    return config_dir() / name


def load_yaml(path) -> dict:
    """Read a YAML mapping; RobotConfigError names the file when it is missing, invalid or not a mapping."""
    try:
        return schema.load_yaml(Path(str(path)).expanduser())
    except schema.ConfigError as e:
        raise RobotConfigError.from_config_error(e) from None


def merge(base: dict, override: dict) -> dict:
    """Recursive dict merge (override wins); neither input is modified."""
    return schema.merge(base, override)


def robot_config(cfg) -> RobotConfig:
    """The validated robot configuration of ``cfg`` (a mapping as from :func:`load_config`, or a RobotConfig)."""
    if isinstance(cfg, RobotConfig):
        return cfg
    try:
        return validate_robot({k: v for k, v in (cfg or {}).items() if k != _REACTIONS})
    except schema.ConfigError as e:
        raise RobotConfigError.from_config_error(e) from None


def reactions_config(data) -> ReactionsConfig:
    """The validated reactions (a mapping as in config/reactions.yaml, or a ReactionsConfig)."""
    if isinstance(data, ReactionsConfig):
        return data
    try:
        return validate_reactions(data)
    except schema.ConfigError as e:
        raise RobotConfigError.from_config_error(e) from None


def part_specs(cfg) -> dict:
    """PartSpec per configured part from ``parts:`` (limits in degrees, max_speed in degrees/second)."""
    rc = robot_config(cfg)
    specs = {}
    for part in PART_JOINTS:
        pc = getattr(rc.parts, part, None)
        if pc is None:
            continue
        joints = PART_JOINTS[part]
        lim = np.asarray(DEFAULT_LIMITS_DEG[part], dtype=float)
        for j, rng in pc.limits.items():
            if j not in joints:
                raise RobotConfigError(f"parts.{part}.limits.{j}", f"{part} has no joint {j!r}")
            lim[joints.index(j)] = [float(rng[0]), float(rng[1])]
        for j in pc.joint_max_speed:
            if j not in joints:
                raise RobotConfigError(f"parts.{part}.joint_max_speed.{j}", f"{part} has no joint {j!r}")
        speeds = [float(pc.joint_max_speed.get(j, pc.max_speed)) for j in joints]
        try:
            specs[part] = PartSpec(part, joints, lim[:, 0], lim[:, 1], np.asarray(speeds, dtype=float))
        except ValueError as e:
            raise RobotConfigError(f"parts.{part}", str(e)) from None
    if not specs:
        raise RobotConfigError("parts", "no part configured")
    return specs


def home_postures(cfg, specs: dict) -> dict:
    """Start posture per part (degrees) from ``home:`` (unlisted joints: 0 clipped into the limits)."""
    rc = robot_config(cfg)
    out = {}
    for part, spec in specs.items():
        h = np.clip(np.zeros(spec.n), spec.lower, spec.upper)
        for j, v in getattr(rc.home, part, {}).items():
            if j not in spec.joints:
                raise RobotConfigError(f"home.{part}.{j}", f"{part} has no joint {j!r}")
            h[spec.index(j)] = float(v)
        out[part] = h
    return out


def build_backend(cfg, clock: Clock, ros_io=None, reactions: ReactionsConfig | None = None):
    """Backend named by ``backend:`` (mock, yarp, ros). ``ros_io`` provides publishers for the ros backend."""
    rc = robot_config(cfg)
    specs = part_specs(rc)
    clog = CommandLog(rc.command_log.max_entries, rc.command_log.file or None, clock.now)
    if rc.backend == "mock":
        from dmp_recognition.robot.mock import MockICub

        blink = reactions.blink if reactions is not None else None
        return MockICub(
            specs,
            clock,
            home_postures(rc, specs),
            rc.mock.stop_deceleration,
            blink.closed if blink else "S24",
            blink.open if blink else "S48",
            clog,
        )
    if rc.backend == "yarp":
        from dmp_recognition.robot.yarp_backend import YarpBackend

        return YarpBackend.from_config(specs, rc.yarp, clock, clog)
    from dmp_recognition.robot.ros_backend import RosTrajectoryBackend

    if ros_io is None:
        raise RobotConfigError("backend", "ros needs the ROS node's publishers (run it through icub_controller_node)")
    return RosTrajectoryBackend.from_config(specs, rc.ros, clock, ros_io, clog, home_postures(rc, specs))


def controller_params(cfg) -> ControllerParams:
    """ControllerParams from ``controller:``, ``world_frames:`` and ``blinker:``."""
    rc = robot_config(cfg)
    c = rc.controller
    return ControllerParams(
        tick_rate=c.tick_rate,
        state_rate=c.state_rate,
        watchdog_timeout=c.watchdog_timeout,
        start_armed=c.start_armed,
        manual_min_speed=c.manual_min_speed,
        manual_timeout_margin=c.manual_timeout_margin,
        world_frames=tuple(rc.world_frames),
        blinker=schema.to_dict(rc.blinker),
        input_timeout=c.input_timeout,
    )


def load_config(robot_file=None, reactions_file=None, overrides: dict | None = None) -> dict:
    """Robot config (default config/icub.yaml) with overrides, and the reactions under ``_reactions``; the robot
    part is validated here (RobotConfigError naming the key), the reactions when the controller is built."""
    cfg = load_yaml(robot_file or config_path("icub.yaml"))
    cfg = merge(cfg, overrides or {})
    robot_config(cfg)
    if _REACTIONS not in cfg:
        cfg[_REACTIONS] = load_yaml(reactions_file or cfg.get("reactions_file") or config_path("reactions.yaml"))
    return cfg


def build_controller(cfg, clock: Clock | None = None, ros_io=None, start: bool = True) -> RobotController:
    """Backend + reactions + safety + controller from a config mapping (see :func:`load_config`).

    Parameters
    ----------
    cfg : dict
        Robot configuration with the reactions under ``_reactions``.
    clock : Clock, optional (default: WallClock())
    ros_io : object, optional
        Publisher bundle of the ROS node (ros backend only).
    start : bool (default: True)
        Call :meth:`RobotController.start` (connects the backend, reads limits, arms the mock if configured).
    """
    clock = clock or WallClock()
    rc = robot_config(cfg)
    rx = reactions_config(cfg.get(_REACTIONS) if isinstance(cfg, dict) else None)
    backend = build_backend(rc, clock, ros_io, rx)
    transform = RootTransform.from_config(schema.to_dict(rc.root_in_world))
    reactions = ReactionLibrary(rx, backend.specs, transform)
    envelope = {p: v for p, v in schema.to_dict(rc.safety.envelope).items() if p in backend.specs}
    ctl = RobotController(backend, reactions, envelope, rc.safety.margin_deg, clock, controller_params(rc))
    if start:
        ctl.start()
    return ctl
