# Reactions of the iCub to a recognition decision (paper section 6), as data. Types, ranges and defaults are in
# dmp_recognition/robot/config_schema.py (ReactionsConfig): postures, counter_action and sequence are the reaction
# itself; the other sections have defaults (shown commented) and carry overrides only. Unknown keys are errors.
# Units: joint values in degrees (iCub/YARP convention), durations in seconds, points in metres (robot root
# frame: x backwards, y to the robot's right, z up). Loaded by dmp_recognition.robot.reactions.ReactionLibrary.

# What a new decision does while a reaction runs:
#   preempt: a decision for another class stops the moving parts, reopens the eyelids, releases the actuators
#            (event "preempted") and starts the new reaction from the current posture; the same class again is
#            refused as a duplicate.
#   ignore:  every decision during a reaction is refused (event "refused", reason "busy").
# preemption: preempt

# Named expressions: emotionInterface commands (part emotion). "Raise both eyebrows" = leb sur + reb sur.
# expressions:
#   surprise: {leb: sur, reb: sur}
#   neutral: {leb: neu, reb: neu}

# Scripted blink: raw eyelid codes (robot specific; the simulator documents S24 closed ... S48 open).
# blink:
#   closed: S24
#   open: S48
#   closed_time: 0.12

# gaze:
#   # auto: gaze controller (iKinGazeCtrl) when the backend has one, else head joints.
#   mode: auto
#   duration: 0.5            # head-joint gaze: constant-time move, s
#   settle_time: 0.8         # gaze-controller gaze: time given to the controller, s
#   neck_origin: [-0.03, 0.0, 0.25]   # centre of the neck rotations in the root frame, m
#   yaw_sign: 1.0            # +1: positive neck_yaw turns the head to the robot's left
#   pitch_sign: 1.0          # +1: positive neck_pitch raises the gaze
#   fixed: {neck_roll: 0.0, eyes_tilt: 0.0, eyes_version: 0.0, eyes_vergence: 10.0}
#   # Used when a decision carries no valid object position (root frame, m).
#   fallback_targets:
#     LO: [-0.50, 0.17, 0.30]
#     RO: [-0.50, -0.17, 0.30]
#   # Reaction targets outside this box (root frame, m) are refused, whatever does the gaze.
#   workspace: {min: [-1.5, -1.0, -0.5], max: [-0.1, 1.0, 1.0]}

# Named keyframes: part, joint targets (deg; unlisted joints keep their target) and the move time (s).
postures:
  head_home:
    part: head
    duration: 1.0
    joints: {neck_pitch: 0.0, neck_roll: 0.0, neck_yaw: 0.0, eyes_tilt: 0.0, eyes_version: 0.0, eyes_vergence: 10.0}
  arm_home:   # the red-ball demo's safe home, hand relaxed
    part: right_arm
    duration: 2.0
    joints: {r_shoulder_pitch: -30.0, r_shoulder_roll: 30.0, r_shoulder_yaw: 0.0, r_elbow: 45.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -5.0, r_wrist_yaw: 0.0}
  # LO (the actor's left object) is on the robot's right (+y root), RO on the robot's left (-y root).
  arm_LO_robot_right:   # outer side of LO
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -55.0, r_shoulder_roll: 65.0, r_shoulder_yaw: 10.0, r_elbow: 50.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -10.0, r_wrist_yaw: 0.0}
  arm_LO_robot_left:    # between the objects, LO's inner side
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -55.0, r_shoulder_roll: 30.0, r_shoulder_yaw: 35.0, r_elbow: 55.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -10.0, r_wrist_yaw: 10.0}
  arm_LO_near:          # the robot's side of LO
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -45.0, r_shoulder_roll: 40.0, r_shoulder_yaw: 20.0, r_elbow: 70.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -20.0, r_wrist_yaw: 0.0}
  arm_RO_robot_right:   # between the objects, RO's inner side
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -55.0, r_shoulder_roll: 20.0, r_shoulder_yaw: 50.0, r_elbow: 55.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -10.0, r_wrist_yaw: 10.0}
  arm_RO_lift:          # lift the forearm before crossing in front of RO
    part: right_arm
    duration: 0.8
    joints: {r_shoulder_pitch: -60.0, r_shoulder_roll: 20.0, r_shoulder_yaw: 35.0, r_elbow: 80.0}
  arm_RO_robot_left:    # outer side of RO (across the body)
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -60.0, r_shoulder_roll: 12.0, r_shoulder_yaw: 70.0, r_elbow: 60.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -10.0, r_wrist_yaw: 20.0}
  arm_RO_near:          # the robot's side of RO
    part: right_arm
    duration: 1.2
    joints: {r_shoulder_pitch: -45.0, r_shoulder_roll: 20.0, r_shoulder_yaw: 55.0, r_elbow: 75.0,
             r_wrist_prosup: 0.0, r_wrist_pitch: -20.0, r_wrist_yaw: 10.0}

# Hand-coded counter action: the robot's hand goes to the side of the object opposite to the one the actor
# approaches from. Actor and robot face each other, so the actor's right is the robot's left:
#   R (actor comes from the object's right, = robot's left side)  -> robot hand on the robot's right side
#   L (actor comes from the object's left, = robot's right side)  -> robot hand on the robot's left side
#   D (actor comes straight, from the actor's side)               -> the robot's own (near) side
counter_action:
  side: {R: robot_right, L: robot_left, D: near}
  gestures:   # object -> side -> keyframes (postures above), in order
    LO: {robot_right: [arm_LO_robot_right], robot_left: [arm_LO_robot_left], near: [arm_LO_near]}
    RO: {robot_right: [arm_RO_robot_right], robot_left: [arm_RO_lift, arm_RO_robot_left], near: [arm_RO_near]}

# The reaction, step by step. wait: false starts the next step at once (default true; blink default false).
sequence:
  - {name: surprise, do: expression, expression: surprise}
  - {name: blink, do: blink, wait: false}
  - {name: look_at_object, do: gaze, target: object, wait: false}
  - {name: counter_action, do: counter_action}
  - {name: hold, do: hold, duration: 1.5}
  - {name: arm_home, do: posture, posture: arm_home, wait: false}
  - {name: head_home, do: posture, posture: head_home}
  - {name: neutral, do: expression, expression: neutral}

# motion:
#   timeout_factor: 1.5   # a waited move is aborted after timeout_factor * expected time + timeout_margin
#   timeout_margin: 1.0   # s
#   min_speed: 1.0        # deg/s, smallest reference speed of a keyframe move
#   done_grace: 0.05      # s, "motion done" is not trusted earlier (encoders lag the command)
