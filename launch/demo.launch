<launch>
  <!-- Demo on simulated hardware: VZ4000 device simulator streaming test trials over a pseudo-terminal
       (no network port) -> VZ4000 driver -> LCM (private URL) -> recognizer -> mock iCub.
         roslaunch dmp_recognition demo.launch               rviz:=true opens config/recognition.rviz
       Trials: the test split of the generated reaching set (written once under $ROS_HOME/dmp_recognition),
       or trials:=FOLDER (on-disk trial format). Undeclared arguments (typos) stop the launch. -->
  <arg name="trials" default="" doc="trial folder to stream (on-disk trial format); empty: the generated reaching test split"/>
  <arg name="limit" default="24" doc="trials streamed (then again with loop)"/>
  <arg name="loop" default="true" doc="stream the trials again after the last"/>
  <arg name="speed" default="1.0" doc="playback speed; device time (the recognizer's time base) is unchanged"/>
  <arg name="rest" default="1.0" doc="rest between trials, s (make demo uses 4 s: each reaction completes)"/>
  <arg name="model" default="$(find dmp_recognition)/models/reaching_paper" doc="behaviour library folder"/>
  <arg name="mode" default="paper" doc="recognizer mode (paper, reanchored, ...)"/>
  <arg name="upsilon" default="1.9" doc="decision threshold of the ratio rule (>= 1)"/>
  <arg name="mode_params" default="{}" doc="YAML mapping of the mode's parameters, e.g. &quot;{horizon: 3}&quot;"/>
  <arg name="robot" default="true" doc="start the mock iCub controller"/>
  <arg name="lcm_url" default="$(eval 'udpm://239.255.76.67:%d?ttl=0' % (20000 + abs(hash(anon('lcm'))) % 30000))"
       doc="LCM URL of driver and recognizer (default: a random port of the LCM group, ttl=0: nothing leaves this host)"/>
  <arg name="pty" default="/tmp/$(anon vz4000_demo).pty" doc="pseudo-terminal link between simulator and driver"/>
  <arg name="wait" default="false"
       doc="true: the simulator streams only once the recognizer (and the robot) answer, so the first trial is seen whole"/>
  <arg name="sim_required" default="true" doc="false keeps the stack up after the last trial (make demo shuts it down)"/>
  <arg name="rviz" default="false" doc="open rviz with config/recognition.rviz"/>
  <arg name="aggregator" default="false" doc="diagnostic_aggregator with config/analyzers.yaml (package not in Debian)"/>
  <arg name="signal_topics" default="true" doc="per-hypothesis signal topics /recognizer/signal/B_O for rqt_plot"/>
  <arg name="inspection" default="true" doc="start the robot root TF and the inspection tools (launch/inspection.launch)"/>
  <arg name="loop_flag" value="$(eval '--loop' if arg('loop') else '')" doc="(computed) simulator --loop option"/>
  <arg name="wait_flags" value="$(eval ('--wait-for /recognizer/reset' + (' --wait-for /icub_controller/arm' if arg('robot') else '')) if arg('wait') else '')"
       doc="(computed) simulator --wait-for options"/>

  <node name="$(anon launch_args_check)" pkg="dmp_recognition" type="bridge_run.py"
        args="dmp_recognition.ros.bridge_launch_args --launch-file $(find dmp_recognition)/launch/demo.launch"/>

  <node name="vz4000_sim" pkg="dmp_recognition" type="bridge_run.py" output="screen" required="$(arg sim_required)"
        args="dmp_recognition.ros.bridge_demo --trials '$(arg trials)' --config '$(find dmp_recognition)/config/vz4000.yaml'
              --mode pty --link $(arg pty) --limit $(arg limit) --speed $(arg speed) --rest $(arg rest) $(arg wait_flags)
              --events-lcm-url '$(arg lcm_url)' $(arg loop_flag)"/>

  <node name="vz4000_driver" pkg="dmp_recognition" type="bridge_run.py" output="screen" required="true"
        args="dmp_recognition.mocap.driver --config '$(find dmp_recognition)/config/vz4000.yaml'
              --source 'serial://$(arg pty)' --framing ascii --lcm-url '$(arg lcm_url)' --status-interval 0"/>

  <node name="recognizer" pkg="dmp_recognition" type="recognizer_node" output="screen" clear_params="true" required="true">
    <rosparam command="load" file="$(find dmp_recognition)/config/recognizer.yaml"/>
    <param name="model_path" value="$(arg model)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="upsilon" value="$(arg upsilon)"/>
    <rosparam param="mode_params" subst_value="true">$(arg mode_params)</rosparam>
    <param name="input/lcm_url" value="$(arg lcm_url)"/>
    <param name="input/expected_rate_hz" value="$(eval 30.0 * float(arg('speed')))"/>
  </node>

  <include if="$(arg robot)" file="$(find dmp_recognition)/launch/icub_controller.launch">
    <arg name="backend" value="mock"/>
    <arg name="decision_topic" value="/recognizer/decision"/>
  </include>

  <include if="$(arg inspection)" file="$(find dmp_recognition)/launch/inspection.launch">
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="aggregator" value="$(arg aggregator)"/>
    <arg name="signal_topics" value="$(arg signal_topics)"/>
  </include>
</launch>
