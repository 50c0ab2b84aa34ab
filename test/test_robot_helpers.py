"""Shared fixtures of the robot tests: a controller on the mock iCub with a simulated clock."""

from __future__ import annotations

import numpy as np

from dmp_recognition.robot.clock import SimClock
from dmp_recognition.robot.config import build_controller, load_config
from dmp_recognition.robot.model import DecisionInput

#: Object centres in the mocap world frame (the reaching generator's defaults).
WORLD_OBJECTS = {"LO": (0.45, 0.17, 1.15), "RO": (0.45, -0.17, 1.15)}


def make_controller(overrides: dict | None = None, reactions: dict | None = None, start: bool = True):
    """(controller, clock) on the mock backend with the package's config; blinker off unless overridden."""
    clock = SimClock()
    ov = {"blinker": {"enabled": False}}
    ov.update(overrides or {})
    cfg = load_config(overrides=ov)
    if reactions is not None:
        cfg["_reactions"] = reactions
    return build_controller(cfg, clock, start=start), clock


def decision(behaviour: str, obj: str, episode: int = 1, position=None) -> DecisionInput:
    """A decision with the object's world position."""
    return DecisionInput(behaviour, obj, WORLD_OBJECTS[obj] if position is None else position, "world", episode)


def run(ctl, clock, seconds: float, dt: float = 0.01, until=None) -> float:
    """Tick the controller for ``seconds`` of simulated time (or until ``until()``); returns the time used."""
    t0 = clock.now()
    for _ in range(int(round(seconds / dt))):
        clock.advance(dt)
        ctl.tick()
        if until is not None and until():
            break
    return clock.now() - t0


def all_velocities(ctl) -> np.ndarray:
    """Joint velocities of every part of the mock, deg/s."""
    return np.concatenate([ctl.backend.velocities(p) for p in ctl.backend.parts()])
