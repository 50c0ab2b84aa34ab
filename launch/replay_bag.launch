<launch>
  <!-- Replay a rosbag of dmp_recognition/MarkerFrame (e.g. `rosbag record /recognizer/marker_frames` of a
       session, or tools/lcm_log_to_bag.py of an LCM log) into a recognizer whose input is ROS (input/source ros):
         roslaunch dmp_recognition replay_bag.launch bag:=session.bag
       The bag's topic is remapped to a private one so that the replaying recognizer's own ~marker_frames
       output cannot feed back into its input. rosbag play starts once the recognizer is up (wait_for). -->
  <arg name="bag" doc="rosbag holding dmp_recognition/MarkerFrame messages on bag_topic"/>
  <arg name="bag_topic" default="/recognizer/marker_frames" doc="topic of the marker frames in the bag"/>
  <arg name="speed" default="1.0" doc="playback rate factor (rosbag play --rate)"/>
  <arg name="rate_hz" default="30.0" doc="frame rate of the recording, Hz (diagnostics expect rate_hz * speed)"/>
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper" doc="behaviour library folder"/>
  <arg name="mode" default="paper" doc="recognizer mode (paper, reanchored, ...)"/>
  <arg name="upsilon" default="1.9" doc="decision threshold of the ratio rule (>= 1)"/>
  <arg name="mode_params" default="{}" doc="YAML mapping of the mode's parameters, e.g. &quot;{horizon: 3}&quot;"/>
  <arg name="stamp_source" default="host" doc="header stamps: host (the recorded driver times) | receive"/>
  <arg name="wait_for" default="/recognizer/reset" doc="ROS service(s) to wait for before playing, comma-separated"/>
  <arg name="play" default="true" doc="start rosbag play (false: play the bag yourself into /recorded/marker_frames)"/>
  <arg name="player_required" default="false" doc="true: end the launch when the bag is played"/>
  <arg name="rviz" default="false" doc="open rviz with config/recognition.rviz"/>
  <arg name="aggregator" default="false" doc="diagnostic_aggregator with config/analyzers.yaml (package not in Debian)"/>
  <arg name="signal_topics" default="true" doc="per-hypothesis signal topics /recognizer/signal/B_O for rqt_plot"/>
  <arg name="inspection" default="true" doc="start the robot root TF and the inspection tools (launch/inspection.launch)"/>
  <arg name="wait_flags" value="$(eval ' '.join('--wait-for ' + s for s in str(arg('wait_for')).split(',') if s))"
       doc="(computed) --wait-for options of the player"/>
  <arg name="expected_rate" value="$(eval float(arg('rate_hz')) * float(arg('speed')))" doc="(computed) input rate, Hz"/>

  <node name="$(anon launch_args_check)" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_launch_args --launch-file $(find dmp_recognition)/launch/replay_bag.launch"/>

  <node name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen" required="true">
    <rosparam command="load" file="$(find dmp_recognition)/config/recognizer.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="upsilon" value="$(arg upsilon)"/>
    <rosparam param="mode_params" subst_value="true">$(arg mode_params)</rosparam>
    <param name="input/source" value="ros"/>
    <param name="input/status_channel" value=""/>
    <param name="input/expected_rate_hz" value="$(arg expected_rate)"/>
    <param name="output/stamp_source" value="$(arg stamp_source)"/>
    <param name="diagnostics/check_input_latency" value="false"/>
    <remap from="marker_frames" to="/recorded/marker_frames"/>
  </node>

  <node if="$(arg play)" name="bag_replay" pkg="dmp_recognition" type="bridge_run.py" output="screen"
        required="$(arg player_required)"
        args="dmp_recognition.ros.bridge_bagplay '$(arg bag)' --speed $(arg speed) $(arg wait_flags)
              --remap $(arg bag_topic)=/recorded/marker_frames"/>
  <include if="$(arg inspection)" file="$(find dmp_recognition)/launch/inspection.launch">
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="aggregator" value="$(arg aggregator)"/>
    <arg name="signal_topics" value="$(arg signal_topics)"/>
  </include>
</launch>
