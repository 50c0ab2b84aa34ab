"""Static TF of the robot root in the mocap world frame, from the iCub controller's configuration.

``root_in_world`` of ``config/icub.yaml`` (position in metres, extrinsic roll-pitch-yaw in degrees) is the pose of
the robot root frame in the world frame; this node latches it on ``/tf_static`` as ``parent -> child`` (default
``world -> robot_root``), so rviz shows the robot next to the observed wrist and objects. Run by the launch files
(``<node type="bridge_run.py" args="dmp_recognition.ros.bridge_static_tf --config ..."/>``).
"""

from __future__ import annotations

import argparse
import sys


def root_transform(config_path: str, parent: str = "world", child: str = "robot_root"):
    """``geometry_msgs/TransformStamped`` of the robot root (``root_in_world`` of ``config_path``).

    Raises ValueError (one line) for an unreadable file or a bad ``root_in_world``.
    """
    from geometry_msgs.msg import TransformStamped
    from scipy.spatial.transform import Rotation

    from dmp_recognition import schema
    from dmp_recognition.robot.config import robot_config

    try:
        root = robot_config(schema.load_yaml(config_path)).root_in_world  # defaults of the schema where not set
    except schema.ConfigError as exc:
        raise ValueError(str(exc)) from None
    pos, rpy = list(root.position), list(root.rpy_deg)
    q = Rotation.from_euler("xyz", rpy, degrees=True).as_quat()  # x, y, z, w
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = parent, child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = pos
    (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w) = (
        float(v) for v in q
    )
    return t


def main(argv: list | None = None) -> int:
    """Entry point: ``--config FILE [--parent world] [--child robot_root]``; latches the transform, spins."""
    p = argparse.ArgumentParser(prog="bridge_static_tf", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="iCub controller YAML with root_in_world")
    p.add_argument("--parent", default="world", help="world frame id (the mocap frame)")
    p.add_argument("--child", default="robot_root", help="frame id of the robot root")
    a = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        t = root_transform(a.config, a.parent, a.child)
    except ValueError as exc:
        print(f"bridge_static_tf: error: {exc}", file=sys.stderr)
        return 2
    import rospy
    import tf2_ros

    rospy.init_node("robot_root_tf", anonymous=False)
    t.header.stamp = rospy.Time.now()
    broadcaster = tf2_ros.StaticTransformBroadcaster()
    broadcaster.sendTransform(t)
    rospy.spin()
    return 0
