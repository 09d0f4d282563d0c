# A 6-joint spatial arm with UR5e-type geometry (public DH parameters, assets/ur_arm.xml) and a
# 6-D task: the tool's position and orientation (phi = J is 6 x 6, square). det J =
# a2 a3 s3 s5 (a2 c2 + a3 c23 + d5 s234), so the arm has three singularities, and each waypoint
# is the pose of one of them (forward kinematics of the joint angles in the comments):
#   wrist    q5 = 0: wrist_1 and wrist_3 axes aligned
#   elbow    q3 = 0: upper arm and forearm stretched in line
#   shoulder a2 c2 + a3 c23 + d5 s234 = 0: the wrist over the base axis (in the arm's plane)
# then a regular pose. The pseudo-inverse drives the arm into each; the generic eigenvalue barrier
# (6 rows, gradients exact from mj_jacDot, jacp and jacr) keeps sigma_min >= sqrt(eps) = 0.1.
# Orientation targets are quaternions [w, x, y, z] (MuJoCo's order); the orientation error is the
# world-frame rotation vector of R_ref R^T. Units mix [m] and [rad] in the task (W = I).
name: ur_singularities
description: UR-type 6-joint arm through its wrist, elbow and shoulder singularities (6-D task)
system:
  type: mujoco_arm
  plant: kinematic     # or actuated: the model's position servos (then barrier.sample_margin: 0.003)
  model: ../assets/ur_arm.xml
  site: tool
  joints: [shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3]
  task_components: [x, y, z, rx, ry, rz]
  initial_state: [0.0, -1.3, 1.6, -1.9, 1.3, 0.2]   # [rad]; regular (sigma_min 0.226)
simulation:
  duration: 16.0      # [s]
  control_dt: 0.002   # [s] 500 Hz, a UR controller's rate. At 0.01 s the first step after a
                      # waypoint switch (|u| up to 19 rad/s near the wrist singularity) moves 0.19
                      # rad and, being only first-order safe, dips sigma_min to 0.0966 (< 0.1)
controller:
  kp: 2.0             # [1/s], position and orientation rows alike
  waypoints:
    - target: [-0.502203, -0.399138, 0.497005]            # wrist: q = [0.3, -1.3, 1.5, -1.8, 0, 0.5]
      quat: [0.651288, 0.540825, 0.455531, -0.275360]
      until: 4.0
    - target: [-0.464097, -0.446557, 0.874624]            # elbow: q = [0.5, -0.8, 0, -1.2, 1.2, 0]
      quat: [0.805908, -0.088131, 0.261692, -0.523701]
      until: 8.0
    - target: [-0.139715, -0.144080, 0.630523]            # shoulder: q = [-0.4, -2.2, 1.5, 1.2237, 1, 0.3]
      quat: [0.502660, 0.478125, -0.694117, -0.192175]
      until: 12.0
    - target: [-0.546408, -0.042522, 0.538437]            # regular: q = [-0.2, -1.5, 1.8, -1.6, 1.4, 0]
      quat: [0.633816, 0.150559, -0.050624, -0.756998]
      until: 16.0
barrier:
  type: eigenvalue    # lambda_i(J^T J) - eps, i = 1..6
  eps: 0.01           # lambda_1 >= eps, i.e. sigma_min >= 0.1
  class_k: linear
  gamma: 1.0          # [1/s]
filter:
  solver: proxsuite
baselines:            # settings of the other methods in 'mjcbf compare'
  dls_damping: 0.1          # lambda = sigma_s
  adaptive_lambda_max: 0.2  # 2 sigma_s
  # adaptive_w0 unset: the manipulability w = prod sigma_i of the initial state with its
  # smallest singular value replaced by 2 sigma_s (mjcbf.baselines.resolve_settings)
  nullspace_gain: 1.0       # no effect: d = m, no null space
  scaling_start: 0.2        # slow down below 2 sigma_s ...
  scaling_stop: 0.1         # ... halt an approaching command at sigma_s
video:
  fps: 30
  speed: 2           # [s/s] the 16 s run in 8 s: each 4 s waypoint settles in about 1.5 s
  width: 640
  height: 480
  quality: fast
  camera: overview
