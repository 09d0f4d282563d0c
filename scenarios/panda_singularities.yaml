# MuJoCo Menagerie's Franka Panda as shipped, with its hand (franka_emika_panda/panda.xml: no
# site, so the task point is the hand body's point 0.1034 m along its z axis, between the
# fingertips). The chosen joints are the seven on the chain to the hand: the fingers are not.
# Driven kinematically (qdot = u) to
#   1. the stretched elbow: joint4 at its limit -0.0698 rad, as straight as the Panda gets
#      (sigma_min 0.056 there, below sqrt(eps) = 0.1);
#   2. a hand pose whose given joint vector has joint7 = 3.2 rad, beyond its +-2.8973 rad.
# The pseudo-inverse nominal stretches into the first and leaves the joint ranges for the
# second; the filter keeps sigma_min >= 0.1 and every joint inside its range (less a margin),
# at the Panda's rated joint speeds, and reaches the second pose all the same: the seventh joint
# gives it another arm configuration with the same hand pose. Needs the model files: pip install
# 'mjcbf[menagerie]' (offline) or mujoco-menagerie.
name: panda_singularities
description: Menagerie Panda with its hand to a stretched elbow and past a joint range (6-D task)
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: hand
  offset: [0.0, 0.0, 0.1034]    # [m] in the hand's frame: the fingertips' centre
  task_components: [x, y, z, rx, ry, rz]
  initial_state: {keyframe: home}
simulation:
  duration: 10.0      # [s]
  control_dt: 0.002   # [s] 500 Hz
controller:
  kp: 2.0             # [1/s]
  waypoints:
    - joints: [0.0, 0.5, 0.0, -0.0698, 0.0, 1.0, 0.785]      # [rad] stretched elbow
      until: 5.0
    - joints: [0.0, 0.0, 0.0, -1.5708, 0.0, 1.5708, 3.2]     # joint7 beyond +2.8973
      until: 10.0
barrier:
  type: eigenvalue    # lambda_i(J J^T) - eps, i = 1..6 (d = 6 < m = 7); and the joint ranges
  eps: 0.01           # sigma_min >= 0.1
  class_k: linear
  gamma: 1.0          # [1/s]
  joint_limit_margin: 0.05   # [rad]
filter:
  # [rad/s] the Panda's rated joint speeds
  velocity_limit: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  slack_penalty: 1.0e3
  # gamma_reg unset: d < m, the default 1e-3 of the mean gain at the initial state
baselines:
  dls_damping: 0.1
  adaptive_lambda_max: 0.2
  scaling_start: 0.2
  scaling_stop: 0.1
video:
  fps: 30
  speed: 2           # [s/s] the 10 s run in 5 s: each 5 s waypoint settles in about 2 s
  width: 640
  height: 480
  quality: fast
