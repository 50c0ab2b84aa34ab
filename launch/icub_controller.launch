<launch>
  <!-- iCub controller node. backend: mock (default, simulated iCub), yarp (real iCub / iCubSim over YARP's text
       carrier; starts disarmed, call ~arm), ros (JointTrajectory per part). -->
  <arg name="backend" default=""/>  <!-- "" = from config_file / overlay_file (mock) -->
  <arg name="config_file" default="$(find dmp_recognition)/config/icub.yaml"/>
  <arg name="reactions_file" default="$(find dmp_recognition)/config/reactions.yaml"/>
  <!-- overrides merged over config_file, e.g. $(find dmp_recognition)/config/icub_yarp.yaml for a real robot -->
  <arg name="overlay_file" default=""/>
  <arg name="decision_topic" default="/recognizer/decision"/>
  <!-- REJECTED on these signals after a decision cancels that episode's running reaction -->
  <arg name="signals_topic" default="/recognizer/signals"/>
  <arg name="robot" default=""/>  <!-- YARP port prefix, "" = from the config (/icub) -->
  <arg name="ns" default="/"/>

  <group ns="$(arg ns)">
    <node name="icub_controller" pkg="dmp_recognition" type="icub_controller_node" output="screen" required="true">
      <param name="config_file" value="$(arg config_file)"/>
      <param name="reactions_file" value="$(arg reactions_file)"/>
      <param name="overlay_file" value="$(arg overlay_file)"/>
      <param name="backend" value="$(arg backend)"/>
      <param name="decision_topic" value="$(arg decision_topic)"/>
      <param name="signals_topic" value="$(arg signals_topic)"/>
      <param name="yarp/robot" value="$(arg robot)"/>
    </node>
  </group>
</launch>
