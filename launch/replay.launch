<launch>
  <!-- Replay a recorded LCM log (lcm-logger output, e.g. test/data/vz4000_reaching.lcmlog) into the recognizer:
         roslaunch dmp_recognition replay.launch log:=$(rospack find dmp_recognition)/test/data/vz4000_reaching.lcmlog
       lcm-logplayer starts once the recognizer is up (wait_for) and publishes on a private LCM URL.
       Header stamps default to this node's receive time (the recorded times are in the past). -->
  <arg name="log" doc="LCM log to replay (lcm-logger output)"/>
  <arg name="speed" default="1.0" doc="playback speed factor"/>
  <arg name="rate_hz" default="30.0" doc="frame rate of the recording, Hz (diagnostics expect rate_hz * speed)"/>
  <arg name="channels" default="^VZ4000_(FRAMES|STATUS)$" doc="regular expression of the LCM channels replayed"/>
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper" doc="behaviour library folder"/>
  <arg name="mode" default="paper" doc="recognizer mode (paper, reanchored, ...)"/>
  <arg name="upsilon" default="1.9" doc="decision threshold of the ratio rule (>= 1)"/>
  <arg name="mode_params" default="{}" doc="YAML mapping of the mode's parameters, e.g. &quot;{horizon: 3}&quot;"/>
  <arg name="stamp_source" default="receive" doc="header stamps: receive (this node's receive time) | host (the recorded driver times)"/>
  <arg name="wait_for" default="/recognizer/reset" doc="ROS service(s) to wait for before playing, comma-separated"/>
  <arg name="play" default="true" doc="start lcm-logplayer (false: play the log yourself on lcm_url)"/>
  <arg name="player_required" default="false" doc="true: end the launch when the log is played"/>
  <arg name="lcm_url" default="$(eval 'udpm://239.255.76.67:%d?ttl=0' % (20000 + abs(hash(anon('lcm'))) % 30000))" doc="private LCM URL of the replay (default: a random port of the LCM group, ttl=0)"/>
  <arg name="rviz" default="false" doc="open rviz with config/recognition.rviz"/>
  <arg name="aggregator" default="false" doc="diagnostic_aggregator with config/analyzers.yaml (package not in Debian)"/>
  <arg name="signal_topics" default="true" doc="per-hypothesis signal topics /recognizer/signal/B_O for rqt_plot"/>
  <arg name="inspection" default="true" doc="start the robot root TF and the inspection tools (launch/inspection.launch)"/>
  <arg name="wait_flags" value="$(eval ' '.join('--wait-for ' + s for s in str(arg('wait_for')).split(',') if s))" doc="(computed) --wait-for options of the player"/>
  <arg name="expected_rate" value="$(eval float(arg('rate_hz')) * float(arg('speed')))" doc="(computed) input rate, Hz"/>

  <node name="$(anon launch_args_check)" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_launch_args --launch-file $(find dmp_recognition)/launch/replay.launch"/>

  <node name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen" clear_params="true" required="true">
    <rosparam command="load" file="$(find dmp_recognition)/config/recognizer.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="upsilon" value="$(arg upsilon)"/>
    <rosparam param="mode_params" subst_value="true">$(arg mode_params)</rosparam>
    <param name="input/lcm_url" value="$(arg lcm_url)"/>
    <param name="input/expected_rate_hz" value="$(arg expected_rate)"/>
    <param name="output/stamp_source" value="$(arg stamp_source)"/>
    <param name="diagnostics/check_input_latency" value="false"/>
  </node>

  <node if="$(arg play)" name="lcm_replay" pkg="dmp_recognition" type="bridge_run.py" output="screen"
        required="$(arg player_required)"
        args="dmp_recognition.ros.bridge_logplayer '$(arg log)' --lcm-url '$(arg lcm_url)' --speed $(arg speed)
              --channels '$(arg channels)' $(arg wait_flags)"/>
  <include if="$(arg inspection)" file="$(find dmp_recognition)/launch/inspection.launch">
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="aggregator" value="$(arg aggregator)"/>
    <arg name="signal_topics" value="$(arg signal_topics)"/>
  </include>
</launch>
