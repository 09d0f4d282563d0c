# The paper's Section IV.A: a planar 2-link arm (l1 = l2 = 1 m, qdot = u) is sent first to the
# fully stretched, singular point (sqrt 2, sqrt 2), then to a non-singular target. The barrier
# h = lambda_1(q2) - eps keeps the smallest eigenvalue of J J^T above eps.
name: two_link_singularity
description: 2-link arm driven into its stretched singularity, then to a regular target
system:
  type: mujoco_arm
  plant: kinematic     # qdot = u exactly, the paper's model; actuated: the model's position servos
  model: ../assets/two_link.xml
  site: end_effector
  joints: [shoulder, elbow]
  task_components: [x, y]
  initial_state: [0.285, 1.0]   # [rad]; the arm points at the first target (q1 = pi/4 - q2/2)
simulation:
  duration: 10.0      # [s]
  control_dt: 0.01    # [s]
controller:
  kp: 2.0             # [1/s] zdot_des = kp (z_d - z)
  waypoints:
    - target: [1.4142135623730951, 1.4142135623730951]   # fully stretched: singular
      until: 5.0
    - target: [0.6, 1.2]                                   # regular target
      until: 10.0
barrier:
  type: two_link_analytic   # or eigenvalue: generic and numeric, same lambda_1 (and it adds lambda_2)
  eps: 0.05                 # lambda_1 >= eps, i.e. sigma_min >= 0.224
  class_k: linear
  gamma: 1.0                # [1/s]
filter:
  solver: proxsuite
video:
  fps: 30
  width: 640
  height: 480
  quality: fast
  camera: overview
