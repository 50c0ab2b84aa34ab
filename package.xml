<?xml version="1.0"?>
<package format="3">
  <name>dmp_recognition</name>
  <version>0.1.0</version>
  <description>
    Online action recognition through an action generation mechanism (Akgun, Tunaoglu and Sahin 2010):
    modified Dynamic Movement Primitives with a learned state-dependent forcing term, an online recognizer
    over behaviours x objects, a Visualeyez VZ4000 motion-capture driver on LCM, a ROS recognizer node,
    an iCub controller node (mock or YARP) and an operator console.
  </description>
  <maintainer email="maintainers@dmp-recognition.org">dmp_recognition maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>std_srvs</depend>
  <depend>trajectory_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>visualization_msgs</depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>rostest</test_depend>
</package>
