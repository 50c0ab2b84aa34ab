"""iCub robot layer: one backend interface (mock, YARP text protocol, ROS trajectories), safety, reactions.

No rospy here (the node adapter is :mod:`dmp_recognition.ros.icub_controller`). Units: degrees and
degrees/second toward the robot (YARP convention), radians only in :class:`~.model.JointStateSample`, metres for
points, seconds for time.

Modules: ``model`` (joints, limits, records), ``backend`` (interface, command log), ``mock`` (simulated iCub),
``bottle`` / ``yarp_text`` / ``yarp_backend`` (pure-Python YARP client; its fake peers are in
:mod:`dmp_recognition.testing.fake_yarp`), ``ros_backend`` (JointTrajectory adapter), ``safety``, ``reactions``
(data), ``executor``, ``blinker``, ``controller`` (the safe gate), ``config_schema`` (every configuration key:
type, range, default), ``config`` (YAML -> controller), ``transform`` (world -> root frame).
"""
