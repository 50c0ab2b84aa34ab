# Operator console (scripts/operator_console, dmp_recognition.console). Units: seconds, Hz, m/s, metres.
# Defaults, types and ranges live in dmp_recognition/console/config.py; this file carries overrides only (every key
# is listed below, commented out, with its default). Unknown keys and wrong types are one-line errors naming the key
# (exit code 2); command-line options override single keys (see operator_console --help).
# Relative paths are taken from the package root.

# ros:
#   recognizer_node: /recognizer        # node name of the recognizer; its topics/services are <node>/signals, ...
#   controller_node: /icub_controller   # node name of the iCub controller: <node>/arm, <node>/armed, ...
#   joint_states_topic: /joint_states   # sensor_msgs/JointState published by the controller (config/icub.yaml)
#   diagnostics_topic: /diagnostics
#   node_name: operator_console         # the console's own node name (anonymous suffix added)
#   service_timeout: 2.0                # s: longest wait for a service to exist and answer (arm, e-stop, reset, Upsilon)
#   load_model_timeout: 20.0            # s: ~load_model loads and checks a library before answering
#   health_period: 1.0                  # s between checks of the master and of the nodes (XML-RPC pings)
#   health_timeout: 0.5                 # s: a master / node that does not answer a ping within this is down
#                                       # (must be shorter than health_period)

# display:
#   refresh_rate: 30.0                  # Hz: recognition bars and event log redrawn at most this often (>= mocap rate)
#   panel_rate: 10.0                    # Hz: mocap, robot, status and recording panels redrawn at most this often
#   rate_window: 2.0                    # s over which input rates are measured
#   stale_after: 1.0                    # s without marker frames / signals / joint states after which a panel says so
#   diagnostics_timeout: 3.0            # s without a fresh /diagnostics status (published at 1 Hz) after which its
#                                       # line (input, driver, safety) shows STALE, not its last level; at once when
#                                       # the ROS master goes down
#   log_lines: 2000                     # event log lines kept on screen
#   expected_rate: 30.0                 # Hz, mocap rate the input panel compares against
#   max_joints: 24                      # joint rows shown in the robot panel

# episodes:                             # used only when the recognizer's own parameters cannot be read
#   rest_duration: 0.3                  # s of rest that end an episode (recognizer segmentation/rest_duration)
#   max_episode_duration: 5.0           # s (recognizer segmentation/max_episode_duration)

# recording:                            # record a demonstration: next motion on LCM -> one trial
#   folder: build/recordings/console    # trial folder (manifest.json + trials/); appended to when it exists
#   vz4000_config: config/vz4000.yaml   # LCM URL / channel and marker roles are read from here
#   lcm_url: null                       # null: the running recognizer's ~input/lcm_url (the launch files give it a
#                                       # private URL), else vz4000_config lcm.url (null there: LCM default)
#   channel: null                       # null: the recognizer's ~input/channel, else vz4000_config lcm.frames_channel
#   wrist: null                         # null: the recognizer's ~markers/wrist, else role wrist in vz4000_config
#   objects: null                       # null: the recognizer's ~markers/objects, else role object in vz4000_config
#   behaviours: [R, D, L]               # choices offered for the label (merged with the loaded model's)
#   split: null                         # null: each new recording gets train/validation/test, stratified by
#                                       # (behaviour, object) over the folder and seeded; or train|validation|test
#                                       # for every recording
#   split_fractions: [0.6, 0.2, 0.2]    # train, validation, test shares aimed at per class (sum 1)
#   split_seed: 0                       # seed of the split draw (the same folder and order give the same splits)
#   speed_threshold: 0.05               # m/s: onset above, rest below (the paper's threshold)
#   confirm_frames: 3                   # consecutive frames above the threshold for an onset
#   rest_duration: 0.3                  # s below the threshold that end the motion
#   velocity_window: 5                  # frames of the causal velocity fit (>= 2)
#   pre_roll: 1.0                       # s of frames kept before the onset
#   post_roll: 0.3                      # s of frames kept after the end of the motion
#   pad: 0.5                            # s of rest kept in the trial on each side of the motion
#   min_motion: 0.3                     # s: shorter motions are ignored
#   wait_timeout: 60.0                  # s without an onset -> the recording is abandoned
#   max_motion: 10.0                    # s: a longer motion is abandoned
#   no_frames_timeout: 2.0              # s without any marker frame -> "is the driver running?"
#   keep_raw_log: true                  # also keep the recorded frames as an LCM log under <folder>/raw/
#   min_per_class: 20                   # demonstrations recommended per behaviour and object (shown in the
#                                       # recording panel; docs/lab_setup.md: 15-20; the paper trained on 30)

# training:                             # retrain the behaviour library from the trial folder
#   models_folder: build/models/console # every run writes <models_folder>/<timestamp>/
#   split: train                        # split used: train | validation | test | all (every labelled trial)
#   max_epochs: 3000
#   rollout_epochs: 0
#   hidden: [32, 32]                    # hidden layer sizes of the behaviour networks
#   seed: 0
#   switch: true                        # call the recognizer's ~load_model with the new model on success
#   deploy: true                        # a deployed model folder, as `train --data --out` (false: the library only)
#   finetune_epochs: null               # trajectory fine-tuning of the deployed folder's second library (0: none;
#                                       # null: train's default, 50)
#   multistep_epochs: null              # multi-step fine-tuning of its third library (0: none; null: 400)
#   ensemble: 1                         # members per behaviour (train --ensemble K: K x the training time)
