"""World (mocap) frame -> robot root frame, and head joint angles that fixate a point.

Robot root frame (iCub): x points *backwards*, y to the robot's right, z up; objects in front of the robot have
negative x. The transform is configured as the pose of the root frame in the world frame::

    root_in_world: {position: [x, y, z], rpy_deg: [roll, pitch, yaw]}    # metres, degrees (extrinsic xyz)

so that ``p_root = R^T (p_world - position)`` with ``R`` built from ``rpy_deg`` (scipy's Rotation).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from dmp_recognition.robot.errors import RobotConfigError


class RootTransform:
    """Rigid transform from the mocap world frame to the robot root frame.

    Parameters
    ----------
    position : array-like, shape (3,)
        Origin of the root frame expressed in the world frame, metres.
    rpy_deg : array-like, shape (3,)
        Orientation of the root frame in the world frame, extrinsic roll-pitch-yaw (x, y, z), degrees.
    """

    def __init__(self, position=(0.0, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0)):
        self.position = np.asarray(position, dtype=float).reshape(3)
        self.rpy_deg = np.asarray(rpy_deg, dtype=float).reshape(3)
        if not (np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.rpy_deg))):
            raise RobotConfigError("root_in_world: position and rpy_deg must be finite numbers")
        self.rotation = Rotation.from_euler("xyz", self.rpy_deg, degrees=True).as_matrix()

    @classmethod
    def from_config(cls, cfg: dict | None) -> RootTransform:
        """Build from ``{position: [...], rpy_deg: [...]}`` (missing keys: zero)."""
        cfg = cfg or {}
        try:
            return cls(cfg.get("position", (0.0, 0.0, 0.0)), cfg.get("rpy_deg", (0.0, 0.0, 0.0)))
        except (TypeError, ValueError) as e:
            raise RobotConfigError(f"root_in_world: {e}") from None

    def world_to_root(self, p_world) -> np.ndarray:
        """Map a world point (metres) to the robot root frame (metres)."""
        p = np.asarray(p_world, dtype=float).reshape(3)
        return self.rotation.T @ (p - self.position)

    def root_to_world(self, p_root) -> np.ndarray:
        """Map a root-frame point (metres) to the world frame (metres)."""
        return self.rotation @ np.asarray(p_root, dtype=float).reshape(3) + self.position


def head_angles_for_point(p_root, neck_origin=(0.0, 0.0, 0.0), yaw_sign: float = 1.0, pitch_sign: float = 1.0) -> tuple:
    """Neck yaw and pitch (degrees) that point the head at a root-frame point.

    Parameters
    ----------
    p_root : array-like, shape (3,)
        Target, metres, robot root frame (x backwards, y right, z up).
    neck_origin : array-like, shape (3,)
        Centre of the neck rotations in the root frame, metres.
    yaw_sign : float (default: 1)
        +1 when a positive neck_yaw turns the head to the robot's left, -1 otherwise.
    pitch_sign : float (default: 1)
        +1 when a positive neck_pitch raises the gaze.

    Returns
    -------
    yaw_deg, pitch_deg : float
    """
    d = np.asarray(p_root, dtype=float).reshape(3) - np.asarray(neck_origin, dtype=float).reshape(3)
    forward, left, up = -d[0], -d[1], d[2]
    if forward <= 0 and math.hypot(forward, left) < 1e-9:
        raise ValueError(f"gaze target {list(p_root)} is straight above/below the neck")
    yaw = math.degrees(math.atan2(left, forward))
    pitch = math.degrees(math.atan2(up, math.hypot(forward, left)))
    return yaw_sign * yaw, pitch_sign * pitch
