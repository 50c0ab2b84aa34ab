<launch>
  <!-- Real hardware: VZ4000 driver (-> LCM) + recognizer (LCM -> ROS) + iCub controller (ROS -> robot).

       One machine:   roslaunch dmp_recognition recognition.launch source:=udp://0.0.0.0:9090 model:=/path/model
       Three machines (same checkout path on each, bootstrapped; ssh keys for roslaunch):
         roslaunch dmp_recognition recognition.launch mocap_host:=mocap-pc robot_host:=icub-pc \
                   lcm_url:="udpm://239.255.76.67:7667?ttl=1"
       LCM between machines needs ttl >= 1 (multicast on the LAN); ttl=0 keeps it on one host. -->

  <!-- VZ4000 device: transport address and framing (see scripts/vz4000_driver -help) -->
  <arg name="source" default="udp://0.0.0.0:9090" doc="VZ4000 transport: udp://HOST:PORT | tcp://HOST:PORT | /dev/ttyUSB0 | serial:///dev/ttyS0?baudrate=115200"/>
  <arg name="framing" default="astrobee" doc="astrobee (UDP float64 datagrams) | ascii (KU lines, serial)"/>
  <arg name="driver_config" default="$(find dmp_recognition)/config/vz4000.yaml" doc="VZ4000 driver YAML (markers, calibration)"/>
  <!-- recognizer -->
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper" doc="behaviour library folder (use a model trained on your set-up)"/>
  <arg name="mode" default="paper" doc="recognizer mode (paper, reanchored, ...)"/>
  <arg name="upsilon" default="1.9" doc="decision threshold of the ratio rule (>= 1)"/>
  <arg name="mode_params" default="{}" doc="YAML mapping of the mode's parameters, e.g. &quot;{horizon: 3}&quot;"/>
  <arg name="recognizer_config" default="$(find dmp_recognition)/config/recognizer.yaml" doc="recognizer node YAML (private parameters)"/>
  <!-- robot: backend mock | yarp | ros (icub_controller.launch); robot = YARP port prefix ("" = config) -->
  <arg name="robot_backend" default="yarp" doc="iCub controller backend: mock | yarp | ros"/>
  <arg name="robot" default="" doc="YARP port prefix (empty: from the config, /icub)"/>
  <arg name="robot_overlay" default="$(eval find('dmp_recognition') + '/config/icub_yarp.yaml' if arg('robot_backend') == 'yarp' else '')" doc="YAML merged over config/icub.yaml (default: config/icub_yarp.yaml for the yarp backend)"/>
  <!-- LCM URL shared by driver and recognizer ("" = LCM's default: $LCM_DEFAULT_URL or udpm://239.255.76.67:7667) -->
  <arg name="lcm_url" default="" doc="LCM URL shared by driver and recognizer (empty: LCM's default; ttl=1 or more between machines)"/>
  <arg name="input_source" default="lcm" doc="recognizer input: lcm (the driver) | ros (MarkerFrame on input_topic)"/>
  <arg name="input_topic" default="/vz4000/marker_frames" doc="ROS topic of the marker frames when input_source is ros"/>
  <arg name="rviz" default="false" doc="open rviz with config/recognition.rviz"/>
  <arg name="aggregator" default="false" doc="diagnostic_aggregator with config/analyzers.yaml (package not in Debian)"/>
  <arg name="signal_topics" default="true" doc="per-hypothesis signal topics /recognizer/signal/B_O for rqt_plot"/>
  <!-- what to start -->
  <arg name="driver" default="true" doc="start the VZ4000 driver"/>
  <arg name="controller" default="true" doc="start the iCub controller"/>
  <!-- machines (localhost = this machine, no ssh) -->
  <arg name="mocap_host" default="localhost" doc="machine of the VZ4000 driver (localhost: this machine, no ssh)"/>
  <arg name="recognizer_host" default="localhost" doc="machine of the recognizer"/>
  <arg name="robot_host" default="localhost" doc="machine of the iCub controller"/>
  <arg name="ssh_user" default="$(optenv USER root)" doc="ssh user on the remote machines"/>
  <arg name="env_loader" default="$(find dmp_recognition)/src/dmp_recognition/ros/bridge_env_loader.py" doc="roslaunch env-loader on the remote machines"/>

  <machine name="mocap" address="$(arg mocap_host)" user="$(arg ssh_user)" env-loader="$(arg env_loader)"/>
  <machine name="recognition" address="$(arg recognizer_host)" user="$(arg ssh_user)" env-loader="$(arg env_loader)"/>

  <node name="$(anon launch_args_check)" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_launch_args --launch-file $(find dmp_recognition)/launch/recognition.launch"/>

  <node if="$(arg driver)" machine="mocap" name="vz4000_driver" pkg="dmp_recognition" type="bridge_run.py"
        output="screen" respawn="true" respawn_delay="2"
        args="dmp_recognition.mocap.driver --config '$(arg driver_config)' --source '$(arg source)'
              --framing $(arg framing) --lcm-url '$(arg lcm_url)'"/>

  <node machine="recognition" name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen" clear_params="true"
        required="true">
    <rosparam command="load" file="$(arg recognizer_config)"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="upsilon" value="$(arg upsilon)"/>
    <rosparam param="mode_params" subst_value="true">$(arg mode_params)</rosparam>
    <param name="input/lcm_url" value="$(arg lcm_url)"/>
    <param name="input/source" value="$(arg input_source)"/>
    <remap from="marker_frames" to="$(arg input_topic)"/>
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
  <!-- inspection tools on this machine -->
  <machine name="operator" address="localhost" default="true"/>
  <include file="$(find dmp_recognition)/launch/inspection.launch">
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="aggregator" value="$(arg aggregator)"/>
    <arg name="signal_topics" value="$(arg signal_topics)"/>
  </include>
</launch>
