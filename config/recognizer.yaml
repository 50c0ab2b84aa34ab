# Recognizer node (scripts/recognizer_node, dmp_recognition.ros.recognizer_node). Loaded into the node's private
# namespace by launch/recognition.launch, demo.launch and replay.launch; launch arguments override single keys.
# The defaults live in the code (dmp_recognition.ros.params); the commented lines below document every key with
# its default: uncomment a line (and its section line) to override it. Units: metres, seconds, Hz, m/s, m/s^2.
# Every value is checked at start-up (type and range); an unknown key is an error that names it (exit code 2).

model_path: ""                 # REQUIRED: behaviour library folder (metadata.json + weights.pt); absolute or relative
                               # to the package root, e.g. test/data/model_reaching
# mode: paper                  # recognizer mode (paper: open-loop rollouts from onset, eq. 6-7, ratio rule)
# upsilon: 1.9                 # decision threshold of the ratio rule rs_1 / rs_2 (>= 1; .inf never decides)
# rollout_rate_hz: 30.0        # sampling rate of the simulated behaviours (paper mode: the mocap rate), <= 1000
# rollout_horizon: 0.2         # s simulated at onset and per extension (<= 60; latency knob only)
# mode_params: {}              # parameters of a mode other than paper, e.g. {horizon: 3}
# diagnostic_period: 1.0       # s between /diagnostics updates (diagnostic_updater), 0.01 .. 3600

# markers:
#   wrist: wrist               # marker name of the actor's wrist (config/vz4000.yaml, role wrist)
#   objects: [LO, RO]          # object names = marker names; or a mapping {object name: marker name}

# segmentation:                # episode logic (dmp_recognition.recognition.episodes)
#   speed_threshold: 0.05      # m/s: onset above, rest below (the paper's threshold)
#   confirm_frames: 3          # consecutive frames above the threshold for an onset
#   rest_duration: 0.3         # s below the threshold that end an episode
#   velocity_window: 5         # frames of the causal velocity fit
#   max_episode_duration: 5.0  # s (<= 60); an episode ends after this even without a rest
#   track_loss_reset: 0.15     # s; while idle, a wrist reappearing after a longer gap starts a fresh motion
#                              # history (null: off)

# input:
#   source: lcm                # lcm (the driver's channel) | ros (dmp_recognition/MarkerFrame on topic, e.g. rosbag play)
#   topic: marker_frames       # ROS input topic (source ros), relative: <remap from="marker_frames" to="..."/>
#   lcm_url: ""                # "" = LCM default ($LCM_DEFAULT_URL or udpm://239.255.76.67:7667)
#   channel: VZ4000_FRAMES     # dmp_recognition_lcm.marker_frame_t from the driver
#   status_channel: VZ4000_STATUS  # dmp_recognition_lcm.driver_status_t, shown in diagnostics ("" = ignore)
#   time_source: auto          # auto (device time when finite, else host time) | device | host
#   time_reset_threshold: 1.0  # s; a frame this much older than the previous one restarts the episode logic
#   max_frame_gap: 1.0         # s; a frame this much newer than the previous one ends the episode (null: off)
#   object_hold: 10.0          # s an occluded object keeps its last position (.inf: for ever)
#   queue_size: 1000           # frames buffered between the LCM thread and the recognizer thread (oldest dropped)
#   expected_rate_hz: 30.0     # input rate the diagnostics expect

# gates:                       # plausibility of the input; failing positions count as not seen
#   workspace_min: [-1.0, -1.5, 0.0]   # m, world frame: corner of the box the wrist and objects can be in
#   workspace_max: [2.0, 1.5, 2.5]     # m, the opposite corner (set both from your calibration)
#   max_speed: 10.0            # m/s between two accepted wrist positions
#   max_acceleration: 500.0    # m/s^2 over three accepted wrist positions
#   min_frame_interval: null   # s; frames closer than this to the previous one are dropped (0: off; null: half
#                              # the period of input/expected_rate_hz, at most 0.005)
#   reference_timeout: 0.25    # s an accepted wrist position stays the reference of the speed gates

# frames:                      # TF
#   world: ""                  # parent frame; "" = the frame_id of the LCM frames (the driver's calibration)
#   wrist: wrist               # child frame of the wrist marker
#   object_prefix: object_     # child frame of object O: object_prefix + O

# output:
#   stamp_source: host         # header stamps: host (driver's receive time of the frame) | receive (this node's)
#   tf: true
#   marker_frames: true        # ~marker_frames (dmp_recognition/MarkerFrame)
#   visualization: true        # ~visualization (visualization_msgs/MarkerArray)
#   visualization_rate_hz: 10.0  # 0.01 .. 100
#   path_points: 300           # longest observed path drawn, frames
#   lookahead: 0.5             # s of the simulated paths drawn beyond the current time
#   line_width: 0.005          # m
#   object_scale: 0.05         # m, object sphere diameter
#   queue_size: 100            # rospy publisher queues

# diagnostics:                 # /diagnostics every ~diagnostic_period s
#   hardware_id: vz4000
#   window: 5.0                # s over which rates, latencies and occlusions are measured
#   rate_tolerance: 0.2        # accepted relative deviation from input/expected_rate_hz
#   stale_timeout: 1.0         # s without a frame -> error
#   check_input_latency: true  # input latency = receive time - driver utime (false for replayed logs)
#   late_threshold: 0.05       # s of input latency above which a frame counts as late
#   latency_warn: 0.01         # s; warn when the p99 processing latency exceeds it
#   occlusion_warn: 0.2        # warn when the wrist is invisible in more than this fraction of the window
