<launch>
  <!-- iCub controller node. backend: mock (default, simulated iCub), yarp (real iCub / iCubSim over YARP's text
       carrier; starts disarmed, call ~arm), ros (JointTrajectory per part). Empty arguments leave the value of
       config_file / overlay_file in place. -->
  <arg name="backend" default="" doc="mock | yarp | ros; empty = from config_file / overlay_file (mock)"/>
  <arg name="config_file" default="$(find dmp_recognition)/config/icub.yaml"
       doc="robot configuration (YAML, keys of dmp_recognition.robot.config)"/>
  <arg name="reactions_file" default="$(find dmp_recognition)/config/reactions.yaml"
       doc="reactions as data (expressions, postures, counter action, sequence)"/>
  <arg name="overlay_file" default=""
       doc="overrides merged over config_file, e.g. $(find dmp_recognition)/config/icub_yarp.yaml for a real robot"/>
  <arg name="decision_topic" default="/recognizer/decision" doc="dmp_recognition/Decision input"/>
  <arg name="signals_topic" default="/recognizer/signals"
       doc="dmp_recognition/RecognitionSignals: REJECTED after a decision cancels that episode's reaction; also
            feeds the input watchdog"/>
  <arg name="robot" default="" doc="YARP port prefix with or without the slash (icub, icubSim); empty = config"/>
  <arg name="yarp_host" default=""
       doc="YARP name server address; empty = read from the YARP conf file of the namespace"/>
  <arg name="yarp_port" default="" doc="YARP name server TCP port (with yarp_host); empty = config (10000)"/>
  <arg name="yarp_namespace" default=""
       doc="YARP namespace whose conf file gives the name server (e.g. /icub -> _icub.conf); empty = $YARP_NAMESPACE,
            else yarp_namespace.conf, else /root"/>
  <arg name="ns" default="/" doc="ROS namespace of the node"/>

  <group ns="$(arg ns)">
    <node name="icub_controller" pkg="dmp_recognition" type="icub_controller_node" output="screen" required="true">
      <param name="config_file" value="$(arg config_file)"/>
      <param name="reactions_file" value="$(arg reactions_file)"/>
      <param name="overlay_file" value="$(arg overlay_file)"/>
      <param name="backend" value="$(arg backend)"/>
      <param name="decision_topic" value="$(arg decision_topic)"/>
      <param name="signals_topic" value="$(arg signals_topic)"/>
      <param name="yarp/robot" value="$(arg robot)"/>
      <param name="yarp/name_server/host" value="$(arg yarp_host)"/>
      <param name="yarp/name_server/port" value="$(arg yarp_port)"/>
      <param name="yarp/name_server/namespace" value="$(arg yarp_namespace)"/>
    </node>
  </group>
</launch>
