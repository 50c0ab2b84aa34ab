<launch>
  <!-- Real hardware: VZ4000 driver (-> LCM) + recognizer (LCM -> ROS) + iCub controller (ROS -> robot).

       One machine:   roslaunch dmp_recognition recognition.launch source:=udp://0.0.0.0:9090 model:=/path/model
       Three machines (same checkout path on each, bootstrapped; ssh keys for roslaunch):
         roslaunch dmp_recognition recognition.launch mocap_host:=mocap-pc robot_host:=icub-pc \
                   lcm_url:="udpm://239.255.76.67:7667?ttl=1"
       LCM between machines needs ttl >= 1 (multicast on the LAN); ttl=0 keeps it on one host. -->

  <!-- VZ4000 device: transport address and framing (see scripts/vz4000_driver -help) -->
  <arg name="source" default="udp://0.0.0.0:9090"/>  <!-- udp://HOST:PORT | tcp://HOST:PORT | /dev/ttyUSB0 | serial:///dev/ttyS0?baudrate=115200 -->
  <arg name="framing" default="astrobee"/>           <!-- astrobee (UDP float64 datagrams) | ascii (KU lines, serial) -->
  <arg name="driver_config" default="$(find dmp_recognition)/config/vz4000.yaml"/>
  <!-- recognizer -->
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper"/>  <!-- use a model trained on your set-up -->
  <arg name="mode" default="paper"/>
  <arg name="upsilon" default="1.9"/>
  <arg name="mode_params" default="{}"/>      <!-- YAML mapping of the mode's parameters, e.g. "{horizon: 3}" -->
  <arg name="recognizer_config" default="$(find dmp_recognition)/config/recognizer.yaml"/>
  <!-- robot: backend mock | yarp | ros (icub_controller.launch); robot = YARP port prefix ("" = config) -->
  <arg name="robot_backend" default="yarp"/>
  <arg name="robot" default=""/>
  <arg name="robot_overlay" default="$(eval find('dmp_recognition') + '/config/icub_yarp.yaml' if arg('robot_backend') == 'yarp' else '')"/>
  <!-- LCM URL shared by driver and recognizer ("" = LCM's default: $LCM_DEFAULT_URL or udpm://239.255.76.67:7667) -->
  <arg name="lcm_url" default=""/>
  <!-- what to start -->
  <arg name="driver" default="true"/>
  <arg name="controller" default="true"/>
  <!-- machines (localhost = this machine, no ssh) -->
  <arg name="mocap_host" default="localhost"/>
  <arg name="recognizer_host" default="localhost"/>
  <arg name="robot_host" default="localhost"/>
  <arg name="ssh_user" default="$(optenv USER root)"/>
  <arg name="env_loader" default="$(find dmp_recognition)/src/dmp_recognition/ros/bridge_env_loader.py"/>

  <machine name="mocap" address="$(arg mocap_host)" user="$(arg ssh_user)" env-loader="$(arg env_loader)"/>
  <machine name="recognition" address="$(arg recognizer_host)" user="$(arg ssh_user)" env-loader="$(arg env_loader)"/>

  <node if="$(arg driver)" machine="mocap" name="vz4000_driver" pkg="dmp_recognition" type="bridge_run.py"
        output="screen" respawn="true" respawn_delay="2"
        args="dmp_recognition.mocap.driver --config '$(arg driver_config)' --source '$(arg source)'
              --framing $(arg framing) --lcm-url '$(arg lcm_url)'"/>

  <node machine="recognition" name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen"
        required="true">
    <rosparam command="load" file="$(arg recognizer_config)"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="upsilon" value="$(arg upsilon)"/>
    <rosparam param="mode_params" subst_value="true">$(arg mode_params)</rosparam>
    <param name="input/lcm_url" value="$(arg lcm_url)"/>
  </node>

  <!-- the iCub controller's own launch file; the robot machine is the default for the nodes it declares -->
  <group if="$(arg controller)">
    <machine name="robot" address="$(arg robot_host)" user="$(arg ssh_user)" env-loader="$(arg env_loader)"
             default="true"/>
    <include file="$(find dmp_recognition)/launch/icub_controller.launch">
      <arg name="backend" value="$(arg robot_backend)"/>
      <arg name="overlay_file" value="$(arg robot_overlay)"/>
      <arg name="robot" value="$(arg robot)"/>
      <arg name="decision_topic" value="/recognizer/decision"/>
    </include>
  </group>
</launch>
