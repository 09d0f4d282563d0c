# MuJoCo Menagerie's UR5e torque controlled: its six position servos become motors (ctrl =
# joint torque, limited to the servos' force range, 150 N m / 28 N m), MuJoCo steps at the
# model's 2 ms and the filter runs at 100 Hz, every physics step checked. An operational-space
# PD (task-space inertia, gravity compensated) drives the flange, 6-D task, through the
# wrist singularity (wrist_2 = 0) and the elbow singularity (elbow straight). The nominal
# reaches both; the torque-level filter (mjcbf.cases.arm.torque) keeps sigma_min >= 0.1, the
# joints inside their ranges, the joint speeds below pi rad/s and the torques inside their
# limits. Needs the model files: pip install 'mjcbf[menagerie]'.
name: ur5e_torque
description: Torque-controlled Menagerie UR5e through its wrist and elbow singularities (6-D task)
system:
  type: mujoco_arm
  model: menagerie:universal_robots_ur5e/ur5e.xml
  site: attachment_site     # the flange
  task_components: [x, y, z, rx, ry, rz]
  initial_state: {keyframe: home}
  plant: torque
simulation:
  duration: 6.0       # [s]
  control_dt: 0.01    # [s] 100 Hz; 5 physics steps of 2 ms each
controller:
  kp: 2.0             # [1/s]: the operational-space PD's natural frequency 5 kp = 10 rad/s
  waypoints:
    - joints: [0.3, -1.3, 1.5, -1.8, 0.0, 0.5]       # [rad] wrist singularity
      until: 3.0
    - joints: [0.5, -0.8, 0.0, -1.2, 1.2, 0.0]       # elbow singularity
      until: 6.0
barrier:
  type: eigenvalue    # lambda_i(J^T J) - eps at relative degree two; and the joint ranges
  eps: 0.01           # sigma_min >= 0.1 at every physics step (1.05 sqrt(eps) at the samples)
  class_k: linear
  gamma: 10.0         # [1/s] alpha_1 = alpha_2 of the exponential CBF
  joint_limit_margin: 0.05   # [rad]
filter:
  velocity_limit: 3.14159   # [rad/s] the UR5e's rated speed (the rows hold 0.95 of it)
  solver: daqp
  slack_penalty: 1.0e3
video:
  fps: 30
  width: 640
  height: 480
  quality: fast
