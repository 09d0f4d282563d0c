# MuJoCo Menagerie's UR5e as shipped (universal_robots_ur5e/ur5e.xml: its meshes, joint ranges,
# position servos and 'home' keyframe), driven kinematically (qdot = u) through its three
# singularities, then back to a regular pose. Each waypoint is given as the joint vector whose
# tool pose is the target (forward kinematics of the model):
#   wrist    wrist_2 = 0: wrist_1 and wrist_3 axes aligned
#   elbow    elbow = 0: upper arm and forearm stretched in line
#   shoulder the wrist centre over the base axis (sigma_min 1e-5 at these joints)
# The pseudo-inverse nominal drives the arm into each; the filter keeps sigma_min >= sqrt(eps)
# = 0.1 with the joint ranges as barrier rows and the UR5e's rated joint speed, pi rad/s, as a
# box. Needs the model files: pip install 'mjcbf[menagerie]' (offline), or mujoco-menagerie.
name: ur5e_singularities
description: Menagerie UR5e through its wrist, elbow and shoulder singularities (6-D task)
system:
  type: mujoco_arm
  model: menagerie:universal_robots_ur5e/ur5e.xml
  site: attachment_site     # the flange
  task_components: [x, y, z, rx, ry, rz]
  initial_state: {keyframe: home}   # joints: the six on the chain to the flange
simulation:
  duration: 16.0      # [s]
  control_dt: 0.002   # [s] 500 Hz, the UR controller's rate
controller:
  kp: 2.0             # [1/s], position and orientation rows alike
  waypoints:
    - joints: [0.3, -1.3, 1.5, -1.8, 0.0, 0.5]       # [rad] wrist singularity
      until: 4.0
    - joints: [0.5, -0.8, 0.0, -1.2, 1.2, 0.0]       # elbow singularity
      until: 8.0
    - joints: [-0.4, -2.2, 1.5, 1.22, 1.0, 0.3]      # shoulder singularity
      until: 12.0
    - joints: [-0.4, -1.6, 1.5, -1.2, 1.0, 0.3]      # regular (sigma_min 0.22)
      until: 16.0
barrier:
  type: eigenvalue    # lambda_i(J^T J) - eps, i = 1..6; and the joint-range rows
  eps: 0.01           # lambda_1 >= eps, i.e. sigma_min >= 0.1
  class_k: linear
  gamma: 1.0          # [1/s]
  joint_limit_margin: 0.05   # [rad] inside each range
filter:
  velocity_limit: 3.14159   # [rad/s] |qdot_j| <= pi, the UR5e's rated joint speed
  slack_penalty: 1.0e3      # if the box and the rows ever conflict: relax, count, report
baselines:
  dls_damping: 0.1
  adaptive_lambda_max: 0.2
  scaling_start: 0.2
  scaling_stop: 0.1
video:
  fps: 30
  speed: 2           # [s/s] the 16 s run in 8 s: each 4 s waypoint settles in about 1.5 s
  width: 640
  height: 480
  quality: fast
