<launch>
  <!-- Inspection tools, included by the package's launch files:
         robot root TF     world -> robot_root (root_in_world of the iCub config), static, always
         signal_topics     /recognizer/signal/<behaviour>_<object> (std_msgs/Float64) for rqt_plot
         rviz              config/recognition.rviz (wrist path, simulated paths coloured by signal, objects, TF)
         aggregator        diagnostic_aggregator with config/analyzers.yaml -> /diagnostics_agg (rqt_robot_monitor);
                           the diagnostic_aggregator package is not in Debian bookworm: install it (ROS Noetic)
                           before setting aggregator:=true -->
  <arg name="rviz" default="false" doc="start rviz with config/recognition.rviz (needs the rviz package)"/>
  <arg name="aggregator" default="false"
       doc="start diagnostic_aggregator with config/analyzers.yaml (needs the diagnostic_aggregator package)"/>
  <arg name="signal_topics" default="true" doc="republish each hypothesis' signal on its own topic for rqt_plot"/>
  <arg name="robot_config" default="$(find dmp_recognition)/config/icub.yaml"
       doc="iCub controller YAML whose root_in_world places the robot root in TF"/>
  <arg name="world_frame" default="world" doc="mocap world frame id (parent of the robot root)"/>
  <arg name="robot_frame" default="robot_root" doc="frame id of the robot root"/>
  <arg name="node" default="/recognizer" doc="the recognizer node whose ~signals are split"/>

  <node name="robot_root_tf" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_static_tf --config '$(arg robot_config)' --parent $(arg world_frame)
              --child $(arg robot_frame)"/>
  <node if="$(arg signal_topics)" name="signal_topics" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_signals --input $(arg node)/signals --prefix $(arg node)/signal"/>
  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz" args="-d $(find dmp_recognition)/config/recognition.rviz"/>
  <node if="$(arg aggregator)" name="diagnostic_aggregator" pkg="diagnostic_aggregator" type="aggregator_node">
    <rosparam command="load" file="$(find dmp_recognition)/config/analyzers.yaml"/>
  </node>
</launch>
