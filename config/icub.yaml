# iCub controller node configuration (dmp_recognition.robot). Every key, its type, range and default is defined
# once in dmp_recognition/robot/config_schema.py (RobotConfig); this file carries overrides and documents the keys
# (commented lines show the defaults). Unknown keys and wrong types are errors naming the key (the node exits 2).
# Loaded by launch/icub_controller.launch; config/icub_yarp.yaml overrides it for a real iCub / iCub simulator.
# Units: joint values in degrees and degrees/second (iCub/YARP convention; ROS topics carry radians),
# durations in seconds, rates in Hz, positions in metres.

# backend: mock                       # mock | yarp | ros
# decision_topic: /recognizer/decision
# signals_topic: /recognizer/signals  # RecognitionSignals: REJECTED after a decision cancels a running reaction;
#                                     # every message feeds the input watchdog (controller.input_timeout)
# joint_states_topic: joint_states    # sensor_msgs/JointState (radians, iCub joint names)
# reactions_file: ""                  # "" = the package's config/reactions.yaml
# world_frames: [world]               # Decision.header.frame_id values accepted as the mocap world frame ("" too)
# root_frame: root_link               # header.frame_id of ~events (the frame of target_point: the robot root frame)
# face_frame: head                    # header.frame_id of ~face_state

# Pose of the robot root frame (x backwards, y right, z up) in the mocap world frame of the reaching set-up
# (origin on the floor below the actor, x towards the robot, y to the actor's left, z up). The robot sits
# across the objects facing the actor, so the axes coincide: p_root = R^T (p_world - position).
# root_in_world:
#   position: [0.95, 0.0, 0.85]       # m
#   rpy_deg: [0.0, 0.0, 0.0]          # extrinsic x-y-z, degrees

# controller:
#   tick_rate: 100.0                  # Hz (0, 1000], controller loop (reaction steps, manual trajectories, blinker)
#   state_rate: 50.0                  # Hz (0, 1000], joint/face state publication and encoder polling
#   watchdog_timeout: 0.5             # s (0, 60], without a backend answer -> e-stop latched
#   start_armed: true                 # honoured by the mock only; real backends always start disarmed
#   manual_min_speed: 1.0             # deg/s
#   manual_timeout_margin: 2.0        # s
#   input_timeout: 0.0                # s, input watchdog (0 = off): once the recognizer was heard since arming
#                                     # (decisions or signals), silence this long stops every part and disarms

# diagnostics_rate: 1.0               # Hz (0, 100] (node)

# Built-in blinker (one owner per actuator: paused around the scripted blink). Off for robots that run
# iCubBlinker (see yarp.ports.blinker).
# blinker: {enabled: true, min_interval: 3.0, max_interval: 8.0, seed: 0}   # s between blinks; seed null = random

# Parts driven (null drops one). Configured joint limits (deg) are the simulator's; real backends read them from
# the robot (get llim). max_speed: deg/s for every joint, joint_max_speed: {<joint>: deg/s} over it; refused above.
# parts:
#   head: {max_speed: 100.0, joint_max_speed: {}, limits: {}}      # limits: {<joint>: [lo, hi]} deg
#   right_arm: {max_speed: 50.0, joint_max_speed: {}, limits: {}}

# Start posture of the mock (deg; unlisted joints 0 clipped into the limits).
# home:
#   head: {eyes_vergence: 10.0}
#   right_arm: {r_shoulder_pitch: -30.0, r_shoulder_roll: 30.0, r_shoulder_yaw: 0.0, r_elbow: 45.0,
#               r_wrist_pitch: -5.0, r_hand_finger: 15.0, r_thumb_oppose: 20.0, r_thumb_proximal: 10.0,
#               r_thumb_distal: 10.0, r_index_proximal: 10.0, r_index_distal: 10.0, r_middle_proximal: 10.0,
#               r_middle_distal: 10.0, r_pinky: 10.0}

# safety:
#   margin_deg: 0.0                   # kept from the robot limits (the envelope below does the narrowing)
#   envelope:                         # intersected with the robot limits (deg); a part given here replaces its
#     head:                           # default joints
#       neck_pitch: [-30.0, 20.0]
#       neck_roll: [-10.0, 10.0]
#       neck_yaw: [-45.0, 45.0]
#     right_arm:
#       r_shoulder_pitch: [-80.0, 0.0]
#       r_shoulder_roll: [10.0, 100.0]
#       r_shoulder_yaw: [-20.0, 75.0]
#       r_elbow: [20.0, 100.0]

# mock:
#   stop_deceleration: 2000.0         # deg/s^2

# command_log:
#   max_entries: 10000
#   file: ""                          # "" = memory and the ROS log only; lines: ISO time, backend time, direction,
#                                     # target, text (directions sent, recv, stale, fail, note)

# YARP backend (docs/icub.md). Sender names: <client_name>/<pid>/<part>/<cmd|stop>, <client_name>/<pid>/<port>/cmd.
# yarp:
#   robot: /icub                      # port prefix, with or without the slash (icubSim for the simulator)
#   client_name: /dmp_recognition/icub_controller
#   name_server: {host: "", port: 10000, namespace: "", conf_file: "", protocol: connect}
#                                     # host "": <ip> <port> from the YARP 3 conf file of the namespace
#                                     # ("" = $YARP_NAMESPACE, else yarp_namespace.conf, else /root) in
#                                     # $YARP_CONFIG_HOME | $XDG_CONFIG_HOME/yarp | ~/.config/yarp; protocol legacy
#                                     # = NAME_SERVER query
#   timeout: 0.5                      # s, every socket operation
#   connect_timeout: 1.0              # s
#   reconnect_attempts: 2             # per call, also while a port is not registered again after a restart
#   reconnect_backoff: 0.2            # s
#   vocab_style: bare                 # bare | brackets
#   stop_connection: true             # a second connection per part used only for set stos, opened when arming
#   stop_attempts: 1                  # rounds (stop connection, command connection, both reconnected) per stop;
#                                     # the e-stop sends every stop twice, parts in parallel
#   ports:
#     head: "{robot}/head/rpc:i"
#     right_arm: "{robot}/right_arm/rpc:i"
#     emotions: "{robot}/face/emotions/in"
#     face_raw: ""                    # e.g. "{robot}/face/raw/in"; "" = raw codes through emotions (set raw S24)
#     gaze: ""                        # "" = head joints; "/iKinGazeCtrl/xd:i" (stream) or "/iKinGazeCtrl/rpc"
#     blinker: ""                     # e.g. /iCubBlinker/rpc (paused with stop / resumed with start)
#   emotions_reply: auto              # auto: wait emotions_detect_timeout once for a reply; a face that never
#                                     # answers (a plain reader) is then sent commands without waiting; true | false
#   emotions_detect_timeout: 0.3      # s
#   blinker_pause: stop
#   blinker_resume: start
#   set_position_mode: true           # put joints that are not in pos mode into it when arming
#   done_tolerance_deg: 0.5           # a move is done when get dons says so, or when every encoder stays within
#   done_samples: 3                   # this many degrees of its target for this many reads

# ros:
#   topics:                           # trajectory_msgs/JointTrajectory per part
#     head: /icub/head/command
#     right_arm: /icub/right_arm/command
#   feedback_topic: ""                # sensor_msgs/JointState of the real robot; "" = open-loop model
#   feedback_timeout: 0.5             # s, feedback older than this counts as "backend not answering"
#   face_topic: face_command          # dmp_recognition/FaceState commands
#   stop_duration: 0.1                # s, time_from_start of the hold-position trajectory sent by a stop
