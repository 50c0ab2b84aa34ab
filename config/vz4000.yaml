# VZ4000 motion-capture driver (scripts/vz4000_driver) and device simulator (scripts/vz4000_sim).
#
# This file holds only what differs from the defaults: the lab's markers and calibration. Every other key,
# its default, unit and range is in docs/vz4000.md; `vz4000_driver --print-config` prints the effective
# configuration. Unknown keys, wrong types and values out of range are errors naming the key.
# Units: metres, seconds, Hz unless a key says otherwise (*_mm, *_bytes, *_deg).
# Command-line options override: --source URL, --framing, --lcm-url, --frames-channel, --status-channel,
# --status-interval, --rate (see vz4000_driver --help).
#
# Sections and their most used keys (defaults in brackets):
#   transport: kind [udp] (udp: listen, Astrobee relay | tcp: connect, KU relay | serial: ASCII lines),
#              udp.port [9090], tcp.host/port [127.0.0.1:12345], serial.port [/dev/ttyUSB0], serial.baudrate
#   framing:   kind [astrobee] (float64 UDP datagrams | ascii: "t id x y z id x y z ..."), ascii.extra_token
#   expected_rate_hz [30]: the device frame rate; gaps in device time count dropped frames at this rate
#   hygiene:   repeats, half-updated frames, jump gate (reflections), time gate (implausible device times)
#   lcm:       url [LCM default], frames_channel [VZ4000_FRAMES], status_channel [VZ4000_STATUS]

# Markers by (TCM id, LED id). role: wrist (the actor's right wrist, the recognised end-effector),
# object (an object centre; the name is the object name of the trial format), marker (anything else).
markers:
  - {name: wrist, tcm: 1, led: 1, role: wrist}
  - {name: LO, tcm: 1, led: 2, role: object}
  - {name: RO, tcm: 1, led: 3, role: object}

# Rigid transform world <- tracker: p_world = R p_device + t (p_device in metres after units.scale_to_m).
# One of matrix (4x4) | rotation_matrix (3x3) | quaternion_xyzw | rotation_rpy_deg (extrinsic x, y, z),
# plus translation_m. World frame (dmp_recognition.datasets.reaching): x forward towards the robot, y to the
# actor's left, z up. Here the tracker stands 1.6 m in front of the actor at 1.3 m height looking back at
# the actor: device x -> world -y, device y -> world z (up), device z (depth) -> world -x.
calibration:
  rotation_rpy_deg: [90.0, 0.0, -90.0]
  translation_m: [1.6, 0.0, 1.3]
