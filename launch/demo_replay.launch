<launch>
  <!-- The demo on a recorded LCM log (make demo with DEMO_ARGS "log FILE"): replay.launch (lcm-logplayer into the
       recognizer, the simulator's trial events included for the ground truth) plus the mock iCub. -->
  <arg name="log" doc="LCM log to replay (recorded with the simulator's trial events)"/>
  <arg name="speed" default="1.0" doc="playback speed factor"/>
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper" doc="behaviour library folder"/>
  <arg name="mode" default="paper" doc="recognizer mode (paper, reanchored, ...)"/>
  <arg name="mode_params" default="{}" doc="YAML mapping of the mode's parameters, e.g. &quot;{horizon: 3}&quot;"/>
  <arg name="upsilon" default="1.9" doc="decision threshold of the ratio rule (>= 1)"/>
  <arg name="lcm_url" default="$(eval 'udpm://239.255.76.67:%d?ttl=0' % (20000 + abs(hash(anon('lcm'))) % 30000))" doc="private LCM URL of the replay (default: a random port of the LCM group, ttl=0)"/>
  <arg name="rviz" default="false" doc="open rviz with config/recognition.rviz"/>
  <node name="$(anon launch_args_check)" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_launch_args --launch-file $(find dmp_recognition)/launch/demo_replay.launch"/>
  <include file="$(find dmp_recognition)/launch/replay.launch">
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="log" value="$(arg log)"/>
    <arg name="speed" value="$(arg speed)"/>
    <arg name="model" value="$(arg model)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="mode_params" value="$(arg mode_params)"/>
    <arg name="upsilon" value="$(arg upsilon)"/>
    <arg name="lcm_url" value="$(arg lcm_url)"/>
    <arg name="channels" value="^VZ4000_.*$"/>
    <arg name="stamp_source" value="receive"/>
    <arg name="wait_for" value="/recognizer/reset,/icub_controller/arm"/>
  </include>
  <include file="$(find dmp_recognition)/launch/icub_controller.launch">
    <arg name="backend" value="mock"/>
    <arg name="decision_topic" value="/recognizer/decision"/>
  </include>
</launch>
