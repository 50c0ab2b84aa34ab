# VZ4000 motion-capture driver (scripts/vz4000_driver) and device simulator (scripts/vz4000_sim).
# Units: metres, seconds, Hz unless a key says otherwise. Unknown keys are errors.
# Command-line options override: --source URL, --framing, --lcm-url, --frames-channel, --status-channel,
# --status-interval, --rate (see vz4000_driver --help).

transport:
  kind: udp                  # udp (listen; Astrobee relay) | tcp (connect; KU relay) | serial (ASCII line)
  udp:
    host: 0.0.0.0
    port: 9090               # Astrobee relay default
    recv_buffer_bytes: 1048576
  tcp:
    host: 127.0.0.1
    port: 12345              # KU relay default
    connect_timeout_s: 1.0
    idle_reconnect_s: 5.0    # a connection silent this long is reopened (null: never)
  serial:
    port: /dev/ttyUSB0       # or a pyserial URL: socket://host:port, loop://, rfc2217://host:port
    baudrate: 115200
    poll_interval_s: 0.001   # only for URL handlers without a file descriptor (socket://, loop://)
    reader: process          # process: a reader process copies the device into a 1 MiB pipe | inline
    reader_nice: -10         # nice increment of that reader process where permitted (root / CAP_SYS_NICE)
  read_timeout_s: 0.05       # longest blocking read; bounds the status latency
  max_read_bytes: 65536
  buffer_bytes: 4194304      # received bytes waiting for processing; beyond, input is dropped (bytes_overflowed)
  reconnect:                 # capped exponential back-off between attempts: initial_s * factor^k <= max_s
    initial_s: 0.05
    max_s: 0.5
    factor: 2.0

framing:
  kind: astrobee             # astrobee (float64 UDP datagrams) | ascii (lines "t id x y z id x y z ...")
  max_abs_mm: 100000         # larger coordinates are corrupt data
  astrobee:
    byte_order: little       # the relay sends native order (little-endian on x86)
    max_markers: 512
  ascii:
    extra_token: time_leading   # time_leading | time_trailing | ignore_leading | ignore_trailing
    channel_tcm: 1              # TCM id of "Channel<N>" marker ids (LED id = N)
    max_line_bytes: 65536       # bounded buffer: longer input is discarded up to the next newline
  device_time:
    scale_s: 1.0             # seconds per raw device time unit
    wrap_period: null        # raw units after which the device time wraps (null: no wrap)

expected_rate_hz: 30.0       # device frame rate; gaps in device time count dropped frames

units:
  scale_to_m: 0.001          # device mm -> m

# Markers by (TCM id, LED id). role: wrist (the actor's right wrist, the recognised end-effector),
# object (an object centre; the name is the object name of the trial format), marker (anything else).
markers:
  - {name: wrist, tcm: 1, led: 1, role: wrist}
  - {name: LO, tcm: 1, led: 2, role: object}
  - {name: RO, tcm: 1, led: 3, role: object}
publish_unconfigured: false  # also publish markers not listed above (name "")

# Rigid transform world <- tracker: p_world = R p_device + t (p_device in metres after units.scale_to_m).
# One of matrix (4x4) | rotation_matrix (3x3) | quaternion_xyzw | rotation_rpy_deg (extrinsic x, y, z),
# plus translation_m. World frame (dmp_recognition.datasets.reaching): x forward towards the robot, y to the
# actor's left, z up. Here the tracker stands 1.6 m in front of the actor at 1.3 m height looking back at
# the actor: device x -> world -y, device y -> world z (up), device z (depth) -> world -x.
calibration:
  frame_id: world
  rotation_rpy_deg: [90.0, 0.0, -90.0]
  translation_m: [1.6, 0.0, 1.3]

hygiene:
  drop_repeats: true         # a frame identical to the last received one is a relay re-poll: not republished
  half_updated: drop         # drop | off
  zero_is_invisible: true    # a coordinate exactly 0 means not visible
  jump_gate:                 # reject reflections: |p - p_last| > max_speed_m_s * dt + margin_m
    enabled: true
    max_speed_m_s: 5.0
    margin_m: 0.02
    max_consecutive_rejects: 5   # then accept the new position (the marker really moved)
  time_gate:                 # drop frames whose device time is implausible (counted in time_rejections)
    enabled: true
    max_jump_s: 5.0          # device clock ahead of the host clock, or back, by more than this between frames
    confirm_frames: 3        # consecutive consistent frames that re-anchor on a new time base (tracker restart)

lcm:
  url: null                  # null: LCM default ($LCM_DEFAULT_URL or udpm://239.255.76.67:7667)
  frames_channel: VZ4000_FRAMES
  status_channel: VZ4000_STATUS
  sim_events_channel: VZ4000_SIM_TRIALS   # simulator side channel (trial start / end)
  status_rate_hz: 1.0

status:
  stdout_interval_s: 5.0     # seconds between stdout status lines (0: none)
