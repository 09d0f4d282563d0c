# MuJoCo Menagerie's Franka Panda torque controlled: its seven position servos become motors
# (ctrl = joint torque, limited to the servos' force range, 87 N m / 12 N m), MuJoCo steps at
# the model's 2 ms and the filter runs at 100 Hz, every physics step checked. An
# operational-space PD (task-space inertia, gravity compensated) drives the hand's fingertip
# point, 6-D task, to
#   1. the stretched elbow: joint4 at its limit -0.0698 rad (sigma_min 0.056 there);
#   2. the wrist-aligned pose [0, 0, 0, -0.467, 0, pi/2, -pi/4] (sigma_min ~3e-7).
# The nominal reaches both; the torque-level filter (the singularity at relative degree two,
# mjcbf.cases.arm.torque) keeps sigma_min >= 0.1, the joints inside their ranges less 0.05 rad,
# the joint speeds inside the rated ones and the torques inside their limits. Needs the model
# files: pip install 'mjcbf[menagerie]'.
name: panda_torque
description: Torque-controlled Menagerie Panda to a stretched elbow and a wrist singularity (6-D task)
system:
  type: mujoco_arm
  model: menagerie:franka_emika_panda/panda.xml
  body: hand
  offset: [0.0, 0.0, 0.1034]    # [m] in the hand's frame: the fingertips' centre
  task_components: [x, y, z, rx, ry, rz]
  initial_state: {keyframe: home}
  plant: torque
simulation:
  duration: 6.0       # [s]
  control_dt: 0.01    # [s] 100 Hz; 5 physics steps of 2 ms each
controller:
  kp: 2.0             # [1/s]: the operational-space PD's natural frequency 5 kp = 10 rad/s
  waypoints:
    - joints: [0.0, 0.5, 0.0, -0.0698, 0.0, 1.0, 0.785]       # [rad] stretched elbow
      until: 3.0
    - joints: [0.0, 0.0, 0.0, -0.467, 0.0, 1.5708, -0.7854]   # wrist aligned
      until: 6.0
barrier:
  type: eigenvalue    # lambda_i(J J^T) - eps at relative degree two; and the joint ranges
  eps: 0.01           # sigma_min >= 0.1 at every physics step (1.05 sqrt(eps) at the samples)
  class_k: linear
  gamma: 10.0         # [1/s] alpha_1 = alpha_2 of the exponential CBF
  joint_limit_margin: 0.05   # [rad]
filter:
  # [rad/s] the Panda's rated joint speeds (the rows hold 0.95 of them)
  velocity_limit: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  solver: daqp
  slack_penalty: 1.0e3
video:
  fps: 30
  width: 640
  height: 480
  quality: fast
