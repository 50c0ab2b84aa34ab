<launch>
  <!-- Replay a recorded LCM log (lcm-logger output, e.g. test/data/vz4000_reaching.lcmlog) into the recognizer:
         roslaunch dmp_recognition replay.launch log:=$(rospack find dmp_recognition)/test/data/vz4000_reaching.lcmlog
       lcm-logplayer starts once the recognizer is up (wait_for) and publishes on a private LCM URL.
       Header stamps default to this node's receive time (the recorded times are in the past). -->
  <arg name="log"/>
  <arg name="speed" default="1.0"/>
  <arg name="rate_hz" default="30.0"/>       <!-- frame rate of the recording -->
  <arg name="channels" default="^VZ4000_(FRAMES|STATUS)$"/>
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper"/>
  <arg name="mode" default="paper"/>
  <arg name="upsilon" default="1.9"/>
  <arg name="mode_params" default="{}"/>      <!-- YAML mapping of the mode's parameters, e.g. "{horizon: 3}" -->
  <arg name="stamp_source" default="receive"/>  <!-- receive | host (the recorded driver times) -->
  <arg name="wait_for" default="/recognizer/reset"/>  <!-- ROS service(s) to wait for, comma-separated -->
  <arg name="play" default="true"/>
  <arg name="player_required" default="false"/>  <!-- true: end the launch when the log is played -->
  <arg name="lcm_url" default="$(eval 'udpm://239.255.76.67:%d?ttl=0' % (20000 + abs(hash(anon('lcm'))) % 30000))"/>
  <arg name="wait_flags" value="$(eval ' '.join('--wait-for ' + s for s in str(arg('wait_for')).split(',') if s))"/>
  <arg name="expected_rate" value="$(eval float(arg('rate_hz')) * float(arg('speed')))"/>

  <node name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen" required="true">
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
</launch>
