"""Loading config/icub*.yaml and config/reactions.yaml and building backend + controller from them.

The same dict comes either from a YAML file (tests, benchmarks, CLI) or from the ROS parameter server (the node
loads the YAML into its private namespace). Every key, unit and default is documented in config/icub.yaml.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path

import numpy as np
import yaml

from dmp_recognition.robot.backend import CommandLog
from dmp_recognition.robot.clock import Clock, WallClock
from dmp_recognition.robot.controller import ControllerParams, RobotController
from dmp_recognition.robot.errors import RobotConfigError
from dmp_recognition.robot.model import DEFAULT_LIMITS_DEG, PART_JOINTS, PartSpec
from dmp_recognition.robot.reactions import ReactionLibrary
from dmp_recognition.robot.transform import RootTransform

BACKENDS = ("mock", "yarp", "ros")
CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"


def config_path(name: str) -> Path:
    """Path of a file in the package's config/ folder."""
    return CONFIG_DIR / name


def load_yaml(path) -> dict:
    """Read a YAML mapping; RobotConfigError names the file when it is missing or not a mapping."""
    p = Path(os.path.expanduser(str(path)))
    try:
        with open(p, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except OSError as e:
        raise RobotConfigError(f"cannot read {p}: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise RobotConfigError(f"{p}: invalid YAML: {e}") from None
    if not isinstance(data, dict):
        raise RobotConfigError(f"{p}: expected a YAML mapping at top level")
    return data


def merge(base: dict, override: dict) -> dict:
    """Recursive dict merge (override wins); neither input is modified."""
    out = copy.deepcopy(base)
    for k, v in (override or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def part_specs(cfg: dict) -> dict:
    """PartSpec per configured part from ``parts:`` (limits in degrees, max_speed in degrees/second)."""
    parts_cfg = cfg.get("parts") or {"head": {}, "right_arm": {}}
    specs = {}
    for part, pc in parts_cfg.items():
        if part not in PART_JOINTS:
            raise RobotConfigError(f"parts: unknown part {part!r} (known: {', '.join(PART_JOINTS)})")
        pc = pc or {}
        joints = PART_JOINTS[part]
        lim = np.asarray(DEFAULT_LIMITS_DEG[part], dtype=float)
        for j, rng in (pc.get("limits") or {}).items():
            if j not in joints:
                raise RobotConfigError(f"parts.{part}.limits: unknown joint {j!r}")
            lim[joints.index(j)] = [float(rng[0]), float(rng[1])]
        ms = pc.get("max_speed", 30.0)
        if isinstance(ms, dict):
            default = float(ms.get("default", 30.0))
            speeds = [float(ms.get(j, default)) for j in joints]
        else:
            speeds = [float(ms)] * len(joints)
        if any(not np.isfinite(s) or s <= 0 for s in speeds):
            raise RobotConfigError(f"parts.{part}.max_speed: must be positive degrees/second")
        try:
            specs[part] = PartSpec(part, joints, lim[:, 0], lim[:, 1], speeds)
        except ValueError as e:
            raise RobotConfigError(f"parts.{part}: {e}") from None
    return specs


def home_postures(cfg: dict, specs: dict) -> dict:
    """Start posture per part (degrees) from ``home:`` (unlisted joints: 0 clipped into the limits)."""
    out = {}
    for part, spec in specs.items():
        h = np.clip(np.zeros(spec.n), spec.lower, spec.upper)
        for j, v in ((cfg.get("home") or {}).get(part) or {}).items():
            h[spec.index(j)] = float(v)
        out[part] = h
    return out


def build_backend(cfg: dict, clock: Clock, ros_io=None):
    """Backend named by ``backend:`` (mock, yarp, ros). ``ros_io`` provides publishers for the ros backend."""
    kind = cfg.get("backend", "mock")
    if kind not in BACKENDS:
        raise RobotConfigError(f"backend: {kind!r} not in {BACKENDS}")
    specs = part_specs(cfg)
    lcfg = cfg.get("command_log") or {}
    clog = CommandLog(int(lcfg.get("max_entries", 10000)), lcfg.get("file") or None, clock.now)
    reac = cfg.get("_reactions") or {}
    blink = reac.get("blink") or {}
    if kind == "mock":
        from dmp_recognition.robot.mock import MockICub

        m = cfg.get("mock") or {}
        return MockICub(specs, clock, home_postures(cfg, specs), float(m.get("stop_deceleration", 2000.0)),
                        str(blink.get("closed", "S24")), str(blink.get("open", "S48")), clog)
    if kind == "yarp":
        from dmp_recognition.robot.yarp_backend import YarpBackend

        return YarpBackend.from_config(specs, cfg.get("yarp") or {}, clock, clog)
    from dmp_recognition.robot.ros_backend import RosTrajectoryBackend

    if ros_io is None:
        raise RobotConfigError("backend ros needs the ROS node's publishers (run it through icub_controller_node)")
    return RosTrajectoryBackend.from_config(specs, cfg.get("ros") or {}, clock, ros_io, clog,
                                            home_postures(cfg, specs))


def controller_params(cfg: dict) -> ControllerParams:
    """ControllerParams from ``controller:``, ``world_frames:`` and ``blinker:``."""
    c = cfg.get("controller") or {}
    known = set(ControllerParams.__dataclass_fields__) - {"world_frames", "blinker"}
    bad = set(c) - known
    if bad:
        raise RobotConfigError(f"controller: unknown key(s) {sorted(bad)} (known: {sorted(known)})")
    p = ControllerParams(**c)
    p.world_frames = tuple(cfg.get("world_frames", ("world",)))
    p.blinker = cfg.get("blinker")
    for name in ("tick_rate", "state_rate", "watchdog_timeout"):
        v = getattr(p, name)
        if not (isinstance(v, (int, float)) and v > 0):
            raise RobotConfigError(f"controller.{name}: must be a positive number, got {v!r}")
    return p


def load_config(robot_file=None, reactions_file=None, overrides: dict | None = None) -> dict:
    """Robot config (default config/icub.yaml) with overrides, and the reactions under ``_reactions``."""
    cfg = load_yaml(robot_file or config_path("icub.yaml"))
    cfg = merge(cfg, overrides or {})
    if "_reactions" not in cfg:
        cfg["_reactions"] = load_yaml(reactions_file or cfg.get("reactions_file") or config_path("reactions.yaml"))
    return cfg


def build_controller(cfg: dict, clock: Clock | None = None, ros_io=None, start: bool = True) -> RobotController:
    """Backend + reactions + safety + controller from a config dict (see :func:`load_config`).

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
    backend = build_backend(cfg, clock, ros_io)
    transform = RootTransform.from_config(cfg.get("root_in_world"))
    reactions = ReactionLibrary(cfg.get("_reactions") or {}, backend.specs, transform)
    safety = cfg.get("safety") or {}
    ctl = RobotController(backend, reactions, safety.get("envelope") or {}, float(safety.get("margin_deg", 0.0)),
                          clock, controller_params(cfg))
    if start:
        ctl.start()
    return ctl
